//! `pliant ros2`: a ROS 2 node for a running namespace, speaking
//! rmw_zenoh's wire format over Zenoh. The node is Python (the package's
//! `pliant.ros2`, on Zenoh's own Python binding): this command checks the
//! options, describes the robot from its package, and becomes that
//! process (exec), so that signals and the exit code are the bridge's.
//! Zenoh's Rust crate is not linked into `pliant`: zenoh 1.10.2 with TCP
//! alone is 137 crates the workspace does not build today (`cargo tree`),
//! a bill every user's first build would pay.

use std::os::unix::process::CommandExt;
use std::path::PathBuf;
use std::process::ExitCode;

use anyhow::{Context, Result, bail};
use clap::Args;
use system::TargetArgs;

/// Zenoh's endpoint kinds `--connect`/`--listen` take.
const ENDPOINT_KINDS: [&str; 5] = ["tcp", "udp", "tls", "quic", "unixsock-stream"];

/// What `ros2` and `remote` share: how their Zenoh session proves who
/// it is (user/password, mutual TLS), how long it runs, and the Python
/// that runs it.
#[derive(Debug, Args)]
pub struct SessionArgs {
    /// The user this side presents where the router or peer it connects
    /// to asks (with --auth-password-file; the bridge's --auth-dictionary).
    #[arg(long, value_name = "USER", requires = "auth_password_file")]
    auth_user: Option<String>,
    /// A file whose first line is the password of --auth-user (not on the
    /// command line, where `ps` shows it).
    #[arg(long, value_name = "FILE", requires = "auth_user")]
    auth_password_file: Option<PathBuf>,
    /// Mutual TLS: the CA certificate (PEM) that must have signed every
    /// peer's certificate; with --tls-cert and --tls-key, on tls/
    /// endpoints only (a peer without such a certificate cannot connect).
    #[arg(long, value_name = "FILE", requires_all = ["tls_cert", "tls_key"])]
    tls_ca: Option<PathBuf>,
    /// This side's certificate (PEM), signed by the CA.
    #[arg(long, value_name = "FILE", requires = "tls_ca")]
    tls_cert: Option<PathBuf>,
    /// This side's private key (PEM).
    #[arg(long, value_name = "FILE", requires = "tls_ca")]
    tls_key: Option<PathBuf>,
    /// Stop after this long, s (default: until Ctrl-C).
    #[arg(long, value_name = "S")]
    duration: Option<f64>,
    /// The Python interpreter with the `pliant` package and eclipse-zenoh
    /// (`pip install './python[ros2]'`).
    #[arg(
        long,
        value_name = "PATH",
        env = "PLIANT_PYTHON",
        default_value = "python3"
    )]
    python: PathBuf,
}

impl SessionArgs {
    /// Whether mutual TLS is on.
    fn tls(&self) -> bool {
        self.tls_ca.is_some()
    }

    /// The options checked (the duration's range, the files readable,
    /// every endpoint a tls/ one when TLS is on: a tcp/ endpoint beside it
    /// would let peers in without a certificate), as the Python side's
    /// arguments.
    fn check(&self, endpoints: &[String]) -> Result<Vec<std::ffi::OsString>> {
        let mut out: Vec<std::ffi::OsString> = Vec::new();
        if let Some(d) = self.duration {
            if !(d.is_finite() && d > 0.0) {
                bail!("--duration {d} s: accepted > 0");
            }
            out.extend(["--duration".into(), d.to_string().into()]);
        }
        if self.tls() {
            if let Some(e) = endpoints.iter().find(|e| !e.starts_with("tls/")) {
                bail!(
                    "{e:?} with --tls-ca: accepted tls/ endpoints only (a peer on another would need no certificate)"
                );
            }
        } else if let Some(e) = endpoints.iter().find(|e| e.starts_with("tls/")) {
            bail!("{e:?}: a tls/ endpoint needs --tls-ca, --tls-cert and --tls-key");
        }
        if let Some(u) = &self.auth_user {
            out.extend(["--auth-user".into(), u.into()]);
        }
        for (option, f) in [
            ("--auth-password-file", &self.auth_password_file),
            ("--tls-ca", &self.tls_ca),
            ("--tls-cert", &self.tls_cert),
            ("--tls-key", &self.tls_key),
        ] {
            if let Some(f) = f {
                std::fs::File::open(f).with_context(|| format!("{option} {}", f.display()))?;
                out.extend([option.into(), f.clone().into_os_string()]);
            }
        }
        Ok(out)
    }

    /// Becomes `command` (checked), or says why not: exit 2 for bad
    /// options, 1 for a Python that cannot run.
    fn exec(&self, name: &str, command: Result<std::process::Command>) -> ExitCode {
        match command {
            Ok(mut c) => {
                let e = c.exec();
                eprintln!(
                    "pliant {name}: error: --python {}: cannot run it: {e} (a Python >= 3.11 with `pip install './python[ros2]'`)",
                    self.python.display()
                );
                ExitCode::FAILURE
            }
            Err(e) => {
                eprintln!("pliant {name}: error: {e:#}");
                ExitCode::from(2)
            }
        }
    }
}

/// The system's iceoryx2 options, handed on.
fn iceoryx2_args(c: &mut std::process::Command, robot: &TargetArgs) {
    if let Some(p) = &robot.iceoryx2_prefix {
        c.args(["--iceoryx2-prefix", p]);
    }
    if let Some(p) = &robot.iceoryx2_config {
        c.arg("--iceoryx2-config").arg(p);
    }
}

/// `pliant ros2`.
#[derive(Debug, Args)]
pub struct Ros2Args {
    #[command(flatten)]
    robot: TargetArgs,
    /// ROS_DOMAIN_ID of the graph to join, 0..=232 (the first chunk of
    /// every key).
    #[arg(long, default_value_t = 0, value_name = "ID")]
    domain: u32,
    /// A Zenoh endpoint to connect to, e.g. tcp/127.0.0.1:7447 (the ROS 2
    /// host's router, `ros2 run rmw_zenoh_cpp rmw_zenohd`); repeatable.
    /// Default, with no --listen either: the local router,
    /// tcp/127.0.0.1:7447, as rmw_zenoh's own sessions do.
    #[arg(long, value_name = "ENDPOINT")]
    connect: Vec<String>,
    /// A Zenoh endpoint to listen on for peers, e.g. tcp/127.0.0.1:7448;
    /// repeatable. Default: loopback only (tcp/127.0.0.1, any port): a
    /// non-loopback address opens the bridge to the network, and must be
    /// given here.
    #[arg(long, value_name = "ENDPOINT")]
    listen: Vec<String>,
    /// Most samples per second on each outgoing topic, Hz, 0 < HZ <= 1000
    /// (default: every sample, the loop's own rate).
    #[arg(long, value_name = "HZ")]
    rate: Option<f64>,
    /// Take goals (target_joint, target_pose) from the network; without
    /// it every one is refused and the refusal published on target_reply.
    #[arg(long)]
    allow_commands: bool,
    /// Also relay Pliant's own services (the loop's outputs out; setpoints,
    /// wrenches and configuration requests in, with --allow-commands), so
    /// that `pliant remote` on another host mirrors this namespace there.
    #[arg(long)]
    relay: bool,
    /// Zenoh's user/password authentication: a file of USER:PASSWORD
    /// lines; only peers that present one of them connect (the others'
    /// goals never arrive).
    #[arg(long, value_name = "FILE")]
    auth_dictionary: Option<PathBuf>,
    #[command(flatten)]
    session: SessionArgs,
}

/// `proto/address` with a known proto, or an error naming the option and
/// the value.
fn check_endpoint(option: &str, e: &str) -> Result<()> {
    let ok = e.split_once('/').is_some_and(|(proto, addr)| {
        ENDPOINT_KINDS.contains(&proto) && !addr.is_empty() && !addr.contains(char::is_whitespace)
    });
    if !ok {
        bail!(
            "{option} {e:?}: accepted PROTO/ADDRESS with PROTO one of {} (e.g. tcp/127.0.0.1:7447)",
            ENDPOINT_KINDS.join(", ")
        );
    }
    Ok(())
}

/// The robot as the bridge needs it: joints with their limits (null when
/// unbounded), the end and base frames, the hand's fingers, the links.
fn robot_info(pkg: &robots::Package) -> Result<String> {
    let model = system::config::package_model(pkg)?;
    let bound = |v: f64| v.is_finite().then_some(v);
    let joints: Vec<_> = model
        .joints()
        .iter()
        .map(|j| serde_json::json!({"name": j.name, "lower": bound(j.lower), "upper": bound(j.upper)}))
        .collect();
    let frames = model.frames();
    let info = serde_json::json!({
        "name": pkg.name(),
        "joints": joints,
        "end_frame": frames[model.end_frame().0].name,
        "base_frame": model.body_names()[0],
        "fingers": pkg.gripper.as_ref().map(|g| g.fingers.clone()).unwrap_or_default(),
        "links": frames.iter().map(|f| f.name.clone()).collect::<Vec<_>>(),
    });
    Ok(info.to_string())
}

fn command(a: &Ros2Args) -> Result<std::process::Command> {
    if a.domain > 232 {
        bail!(
            "--domain {}: accepted 0..=232 (ROS 2's domain ids)",
            a.domain
        );
    }
    if let Some(r) = a.rate
        && !(r.is_finite() && r > 0.0 && r <= 1000.0)
    {
        bail!("--rate {r} Hz: accepted 0 < HZ <= 1000");
    }
    for e in &a.connect {
        check_endpoint("--connect", e)?;
    }
    for e in &a.listen {
        check_endpoint("--listen", e)?;
    }
    if let Some(f) = &a.auth_dictionary {
        std::fs::File::open(f).with_context(|| format!("--auth-dictionary {}", f.display()))?;
    }
    let session = a
        .session
        .check(&[a.connect.clone(), a.listen.clone()].concat())?;
    let pkg = a.robot.package().context("--robot")?;
    let ns = a.robot.namespace().context("--ns")?;
    let mut c = std::process::Command::new(&a.session.python);
    c.args(["-m", "pliant.ros2", "--robot-info", &robot_info(&pkg)?]);
    c.args(["--ns", ns.as_str(), "--domain", &a.domain.to_string()]);
    // The defaults speak TLS too when it is on: a tcp/ listener beside it
    // would take peers without a certificate.
    let scheme = if a.session.tls() { "tls" } else { "tcp" };
    let (connect, listen) = match (a.connect.is_empty(), a.listen.is_empty()) {
        (true, true) => (
            vec![format!("{scheme}/127.0.0.1:7447")],
            vec![format!("{scheme}/127.0.0.1:0")],
        ),
        (_, true) => (a.connect.clone(), vec![format!("{scheme}/127.0.0.1:0")]),
        _ => (a.connect.clone(), a.listen.clone()),
    };
    for e in &connect {
        c.args(["--connect", e]);
    }
    for e in &listen {
        c.args(["--listen", e]);
    }
    if let Some(r) = a.rate {
        c.args(["--rate", &r.to_string()]);
    }
    if a.allow_commands {
        c.arg("--allow-commands");
    }
    if a.relay {
        c.arg("--relay");
    }
    if let Some(f) = &a.auth_dictionary {
        c.arg("--auth-dictionary").arg(f);
    }
    c.args(session);
    iceoryx2_args(&mut c, &a.robot);
    Ok(c)
}

/// Run `pliant ros2`: checked, then replaced by the bridge process.
pub fn run(a: Ros2Args) -> ExitCode {
    a.session.exec("ros2", command(&a))
}

/// `pliant remote`.
#[derive(Debug, Args)]
pub struct RemoteArgs {
    #[command(flatten)]
    robot: TargetArgs,
    /// The robot host's bridge (`pliant ros2 --relay --listen ...` there),
    /// e.g. tcp/10.0.0.2:7448; repeatable.
    #[arg(long, value_name = "ENDPOINT", required = true)]
    connect: Vec<String>,
    #[command(flatten)]
    session: SessionArgs,
}

fn remote_command(a: &RemoteArgs) -> Result<std::process::Command> {
    for e in &a.connect {
        check_endpoint("--connect", e)?;
    }
    let session = a.session.check(&a.connect)?;
    let ns = a.robot.namespace().context("--ns")?;
    let mut c = std::process::Command::new(&a.session.python);
    c.args(["-m", "pliant.ros2.remote", "--ns", ns.as_str()]);
    for e in &a.connect {
        c.args(["--connect", e]);
    }
    c.args(session);
    iceoryx2_args(&mut c, &a.robot);
    Ok(c)
}

/// Run `pliant remote`: checked, then replaced by the mirror process.
pub fn run_remote(a: RemoteArgs) -> ExitCode {
    a.session.exec("remote", remote_command(&a))
}
