//! README.md runs as written: every command of every ```sh block, and every
//! workspace file the README names exists.
//!
//! How a command is run:
//! - Its words go unchanged to the program (`tests::readme` splits them as
//!   `sh` does and refuses shell syntax it cannot honour). `pliant`, `hal`,
//!   `sim-plant` and `controller` are the workspace's binaries in the
//!   profile this test was built in (`target/<profile>`, which also comes
//!   first in the children's PATH), and a path `target/<any>/NAME` is that
//!   binary too: `target/release/pliant demo` runs the debug `pliant demo`
//!   under `cargo test`.
//! - Each block gets its own iceoryx2 prefix (`PLIANT_IOX2_PREFIX`), a
//!   scratch directory as working directory and TMPDIR, so blocks run side
//!   by side and beside the other tests; at the end of a block nothing of
//!   its prefix may remain.
//! - `cmd &` starts in the background; the test waits until `pliant status`
//!   shows the controller running (what a user waits for in its table)
//!   before the next line, and at the end of the block stops it with SIGINT
//!   (Ctrl-C after `fg`), which must end it with exit 0. A foreground
//!   `pliant up` runs until Ctrl-C (the README says so): the test waits for
//!   the same status, then sends SIGINT.
//! - Every other command must exit 0 within [`COMMAND_TIMEOUT`] (a bound for
//!   a hung command, not a timing check).
//! - A line whose comment says `needs a Gen3` or `needs a Franka arm` needs
//!   the arm: it must name an `--address`, and the test only checks that the command line parses
//!   (`PLIANT_CHECK_ARGS` makes `pliant` and `hal` parse and exit; for
//!   `swap-hal` the options after `--` are parsed by `hal` as well).
//! - A line whose comment says `run by tests/tests/FILE.rs` (or
//!   `python/tests/FILE.py`, for a command that needs the Python package)
//!   is run as written by that test (which must exist), not here.
//! - Two `cargo` commands are known: `cargo build --release`
//!   is the build `cargo test` has just made (the test checks its binaries
//!   are there), and `cargo test --workspace --locked` would run this test
//!   again, so it is only checked to be the command `.ci/run` runs; the
//!   same for `.ci/pytest` (the Python package's tests).
//!   Any other command the test cannot run fails it.

use std::ffi::OsString;
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

use tests::readme::{self, Block, COMMAND_LANGS, Command};
use tests::{ChildGuard, TestNamespace, assert_clean, bin_dir};

/// Longest a foreground command may take before it counts as hung (the
/// debug-build demo is the longest).
const COMMAND_TIMEOUT: Duration = Duration::from_secs(180);
/// Longest a started system may take until its controller runs.
const READY_TIMEOUT: Duration = Duration::from_secs(60);
/// Longest a system may take to stop after SIGINT.
const STOP_TIMEOUT: Duration = Duration::from_secs(30);
/// The workspace's binaries (the `[[bin]]`s of hal, controller, sim-plant, tools).
const BINARIES: [&str; 4] = ["pliant", "hal", "sim-plant", "controller"];
/// The comments that mark a command needing a real arm.
const ARM_MARKS: [&str; 2] = ["needs a Gen3", "needs a Franka arm"];

/// Block languages and what happens to them.
fn handling(lang: &str) -> Option<&'static str> {
    if COMMAND_LANGS.contains(&lang) {
        return Some("run");
    }
    match lang {
        // Syntax lines (placeholders), diagrams: not commands.
        "text" => Some("not run"),
        // The Configuration section's example: tests/tests/readme_config.rs
        // checks and starts it, and the sh blocks find it saved under the
        // name the README gives (`readme::saved_files`).
        "toml" => Some("run by tests/tests/readme_config.rs"),
        // The Python example: python/tests/test_readme.py runs it against
        // a lockstep system (`.ci/pytest`).
        "python" => Some("run by python/tests/test_readme.py"),
        _ => None,
    }
}

#[test]
fn every_block_has_a_language_the_test_handles() {
    let _machine = tests::shared();
    let all = readme::all_blocks();
    assert!(
        all.iter().any(|b| b.lang == "sh"),
        "README.md has no sh block"
    );
    let bad: Vec<String> = all
        .iter()
        .filter(|b| handling(&b.lang).is_none())
        .map(|b| format!("README line {}: ```{}", b.line, b.lang))
        .collect();
    assert!(
        bad.is_empty(),
        "blocks with a language tests/tests/readme.rs does not handle (label commands ```sh, \
         everything else ```text): {bad:?}"
    );
}

#[test]
fn every_file_the_readme_names_exists() {
    let _machine = tests::shared();
    let root = readme::workspace_root();
    // Top-level entries of the workspace (crates, .ci, ...) and target/.
    let mut roots: Vec<String> = std::fs::read_dir(&root)
        .unwrap()
        .flatten()
        .map(|e| e.file_name().to_string_lossy().to_string())
        .collect();
    roots.push("target".to_string());
    let roots: Vec<&str> = roots.iter().map(|s| s.as_str()).collect();
    let named = readme::named_paths(&readme::text(), &roots);
    assert!(
        named.iter().any(|(_, p)| p == "robots/gen3/robot.toml"),
        "the path scan found {named:?}"
    );
    println!("paths named in README.md: {named:?}");
    let missing: Vec<String> = named
        .iter()
        .filter(|(_, p)| match p.strip_prefix("target/") {
            Some(_) => mapped_binary(p).is_err(),
            None => !root.join(p).exists(),
        })
        .map(|(n, p)| format!("README line {n}: {p}"))
        .collect();
    assert!(
        missing.is_empty(),
        "named in README.md, not there: {missing:?}"
    );
}

#[test]
fn every_sh_block_runs_as_written() {
    // The blocks run real-time systems and recorders: the machine alone.
    let _machine = tests::exclusive();
    let blocks: Vec<Block> = readme::all_blocks()
        .into_iter()
        .filter(|b| COMMAND_LANGS.contains(&b.lang.as_str()))
        .collect();
    assert!(!blocks.is_empty());
    // One block after the other (the real-time ones would compete for the
    // CPUs with the others), each in its own namespace; a panic in one (the
    // leftover check) is reported with the block's line like any failure.
    let results: Vec<(usize, Result<String, String>)> = blocks
        .iter()
        .map(|b| {
            let r = std::thread::scope(|s| s.spawn(|| run_block(b)).join()).unwrap_or_else(|p| {
                Err(p
                    .downcast_ref::<String>()
                    .cloned()
                    .or_else(|| p.downcast_ref::<&str>().map(|s| s.to_string()))
                    .unwrap_or_else(|| "panicked".to_string()))
            });
            (b.line, r)
        })
        .collect();
    let mut failed = Vec::new();
    for (line, r) in results {
        match r {
            Ok(log) => println!("block at README line {line}: ok\n{log}"),
            Err(e) => failed.push(format!("block at README line {line}:\n{e}")),
        }
    }
    assert!(failed.is_empty(), "{}", failed.join("\n\n"));
}

/// One block's scratch: namespace, directory, environment, background jobs.
struct Shell {
    ns: TestNamespace,
    dir: tempfile::TempDir,
    jobs: Vec<(String, ChildGuard)>,
    n: usize,
    /// The `--robot` of the block's system, for `pliant status` (the
    /// package's name is the namespace's default).
    robot: Option<String>,
}

impl Shell {
    fn env(&self) -> Vec<(&'static str, OsString)> {
        let mut path = OsString::from(bin_dir());
        if let Some(p) = std::env::var_os("PATH") {
            path.push(":");
            path.push(p);
        }
        vec![
            ("PATH", path),
            ("PLIANT_IOX2_PREFIX", OsString::from(&self.ns.prefix)),
            ("TMPDIR", self.dir.path().into()),
        ]
    }

    fn spawn(
        &mut self,
        program: &Path,
        args: &[String],
        extra: &[(&'static str, OsString)],
    ) -> ChildGuard {
        self.n += 1;
        let mut env = self.env();
        env.extend(extra.iter().cloned());
        ChildGuard::spawn_env(
            &format!("cmd{}", self.n),
            program,
            args,
            self.dir.path(),
            &env,
        )
    }

    /// Run to completion; `Err` on a timeout or a non-zero exit.
    fn run(
        &mut self,
        words: &[String],
        extra: &[(&'static str, OsString)],
    ) -> Result<String, String> {
        let program = resolve(&words[0])?;
        let mut g = self.spawn(&program, &words[1..], extra);
        let status = g.wait_timeout(COMMAND_TIMEOUT);
        let _ = g.stop();
        let out = format!("stdout:\n{}\nstderr:\n{}", g.stdout_text(), g.stderr_text());
        match status {
            Some(s) if s.success() => Ok(out),
            Some(s) => Err(format!("`{}` exited with {s}\n{out}", words.join(" "))),
            None => Err(format!(
                "`{}` did not finish within {COMMAND_TIMEOUT:?}\n{out}",
                words.join(" ")
            )),
        }
    }

    /// Wait until `pliant status` of this namespace shows the controller
    /// running, while `job` stays alive.
    /// `pliant status` of the block's system.
    fn status(&mut self) -> Result<String, String> {
        let mut words = vec!["pliant".to_string(), "status".to_string()];
        if let Some(r) = &self.robot {
            words.extend(["--robot".to_string(), r.clone()]);
        }
        self.run(&words, &[])
    }

    /// Notes the `--robot` of a command that starts a system.
    fn note_robot(&mut self, words: &[String]) {
        if let Some(i) = words.iter().position(|w| w == "--robot") {
            self.robot = words.get(i + 1).cloned();
        }
    }

    fn wait_ready(&mut self, job: &mut ChildGuard) -> Result<(), String> {
        let end = Instant::now() + READY_TIMEOUT;
        loop {
            if let Some(s) = job.try_wait() {
                return Err(format!(
                    "exited with {s} before the system ran:\n{}",
                    job.stderr_text()
                ));
            }
            let status = self.status();
            if status
                .as_ref()
                .is_ok_and(|o| o.contains("controller: Running"))
            {
                return Ok(());
            }
            if Instant::now() > end {
                return Err(format!(
                    "the controller did not run within {READY_TIMEOUT:?}; last `pliant status`: {status:?}\n\
                     its stderr:\n{}",
                    job.stderr_text()
                ));
            }
            std::thread::sleep(Duration::from_millis(200));
        }
    }

    /// SIGINT, then exit 0 within [`STOP_TIMEOUT`].
    fn interrupt(job: &mut ChildGuard, what: &str) -> Result<(), String> {
        job.signal(libc::SIGINT);
        match job.wait_timeout(STOP_TIMEOUT) {
            Some(s) if s.success() => Ok(()),
            s => Err(format!(
                "`{what}` after Ctrl-C: {s:?} (want exit 0)\nstderr:\n{}",
                job.stderr_text()
            )),
        }
    }
}

/// The workspace binary a README program word stands for.
fn resolve(word: &str) -> Result<PathBuf, String> {
    if word.contains('/') {
        return mapped_binary(word);
    }
    if BINARIES.contains(&word) {
        let p = bin_dir().join(word);
        return if p.exists() {
            Ok(p)
        } else {
            Err(format!("{} is not built", p.display()))
        };
    }
    Err(format!(
        "`{word}` is not a workspace binary the README test can run"
    ))
}

/// `target/<profile>/NAME` → the built NAME of this test's profile.
fn mapped_binary(path: &str) -> Result<PathBuf, String> {
    let name = path
        .strip_prefix("target/")
        .and_then(|r| r.split_once('/'))
        .map(|(_, n)| n)
        .filter(|n| BINARIES.contains(n))
        .ok_or_else(|| format!("`{path}` is not target/<profile>/<workspace binary>"))?;
    let p = bin_dir().join(name);
    if p.exists() {
        Ok(p)
    } else {
        Err(format!("{} is not built", p.display()))
    }
}

fn is_pliant_up(words: &[String]) -> bool {
    words.len() >= 2 && resolve(&words[0]).is_ok_and(|p| p.ends_with("pliant")) && words[1] == "up"
}

fn run_block(block: &Block) -> Result<String, String> {
    let cmds = readme::commands(block)?;
    if cmds.is_empty() {
        return Err("an empty sh block".to_string());
    }
    let mut sh = Shell {
        ns: TestNamespace::new("readme"),
        dir: tempfile::tempdir().unwrap(),
        jobs: Vec::new(),
        n: 0,
        robot: None,
    };
    // The README's commands run from the repository root: the data they
    // name there (`tests/fixtures`, read only) is in the scratch directory
    // too, under the same path.
    std::fs::create_dir(sh.dir.path().join("tests")).unwrap();
    std::os::unix::fs::symlink(
        readme::workspace_root().join("tests/fixtures"),
        sh.dir.path().join("tests/fixtures"),
    )
    .unwrap();
    // The files the README tells its reader to save, under their names.
    for (name, content) in readme::saved_files(&readme::text()) {
        std::fs::write(sh.dir.path().join(&name), content).unwrap();
    }
    let mut log = String::new();
    let mut result = Ok(());
    for c in &cmds {
        log.push_str(&format!("$ {}\n", c.source));
        if let Err(e) = run_command(&mut sh, c, &mut log) {
            result = Err(format!("README line {}: `{}`: {e}", c.line, c.source));
            break;
        }
    }
    // Stop the background jobs, newest first, as Ctrl-C would.
    for (what, mut job) in sh.jobs.drain(..).rev() {
        let r = Shell::interrupt(&mut job, &what);
        if result.is_ok() {
            result = r;
        }
    }
    if result.is_err() {
        // Everything of the block has stopped: leave nothing of its prefix
        // behind (the failure is reported, not the leftovers).
        for f in sh.ns.leftovers() {
            let _ = std::fs::remove_file(f);
        }
        return result.map(|()| log);
    }
    // Nothing of the namespace runs or remains.
    let status = sh.status();
    if status.is_ok() {
        return Err(format!("processes still alive after the block: {status:?}"));
    }
    assert_clean(&sh.ns);
    Ok(log)
}

fn run_command(sh: &mut Shell, c: &Command, log: &mut String) -> Result<(), String> {
    // A line another test runs as written (a long real-time run that
    // needs no machine of its own): that test must exist.
    if let Some(file) = c.comment.as_deref().and_then(|m| {
        m.split_once("run by ")
            .map(|(_, f)| f.split_whitespace().next().unwrap_or(""))
    }) {
        let path = readme::workspace_root().join(file);
        let known = file.starts_with("tests/tests/") || file.starts_with("python/tests/");
        if !known || !path.is_file() {
            return Err(format!("marked `run by {file}`: no such test file"));
        }
        log.push_str(&format!("  (run by {file})\n"));
        return Ok(());
    }
    if c.comment
        .as_deref()
        .is_some_and(|m| ARM_MARKS.iter().any(|a| m.contains(a)))
    {
        return check_parses(sh, c, log);
    }
    if c.background {
        let [words] = c.list.as_slice() else {
            return Err("a background `&&` list".to_string());
        };
        let program = resolve(&words[0])?;
        sh.note_robot(words);
        let mut job = sh.spawn(&program, &words[1..], &[]);
        // Registered first, so it is stopped even if it never gets ready.
        let r = sh.wait_ready(&mut job);
        sh.jobs.push((c.source.clone(), job));
        return r;
    }
    for words in &c.list {
        run_simple(sh, words, log)?;
    }
    Ok(())
}

fn run_simple(sh: &mut Shell, words: &[String], log: &mut String) -> Result<(), String> {
    let line = words.join(" ");
    if words[0] == "cargo" {
        return known_cargo(&line);
    }
    if words[0] == ".ci/pytest" {
        // The Python tests need a venv from PyPI and run the whole
        // python/ suite: `.ci/run` runs them, so here the line is only
        // checked to be there.
        return in_ci_run(&line);
    }
    if is_pliant_up(words) {
        // Runs until Ctrl-C.
        let program = resolve(&words[0])?;
        sh.note_robot(words);
        let mut job = sh.spawn(&program, &words[1..], &[]);
        sh.wait_ready(&mut job)?;
        Shell::interrupt(&mut job, &line)?;
        log.push_str("  (ran until the controller ran, then Ctrl-C: exit 0)\n");
        return Ok(());
    }
    let out = sh.run(words, &[])?;
    if words.get(1).map(String::as_str) == Some("demo") {
        // The README: "writes `pliant-demo.svg`".
        let svg = sh.dir.path().join("pliant-demo.svg");
        if !svg.exists() {
            return Err(format!("no {} after the demo\n{out}", svg.display()));
        }
    }
    log.push_str(&indent(&out));
    Ok(())
}

/// The two cargo commands the README shows (see the module docs).
fn known_cargo(line: &str) -> Result<(), String> {
    match line {
        "cargo build --release" => {
            for b in BINARIES {
                resolve(b)?;
            }
            Ok(())
        }
        "cargo test --workspace --locked" => in_ci_run(line),
        _ => Err("a cargo command the README test does not know how to run".to_string()),
    }
}

/// A test command `.ci/run` must run as written (on a line of its own).
fn in_ci_run(line: &str) -> Result<(), String> {
    let ci = std::fs::read_to_string(readme::workspace_root().join(".ci/run"))
        .map_err(|e| format!(".ci/run: {e}"))?;
    if ci.lines().any(|l| l.trim() == line) {
        Ok(())
    } else {
        Err(format!(".ci/run does not run `{line}`"))
    }
}

/// A `needs a Gen3` (or Franka arm) line: it must name an `--address`, and it must parse.
fn check_parses(sh: &mut Shell, c: &Command, log: &mut String) -> Result<(), String> {
    let [words] = c.list.as_slice() else {
        return Err(format!(
            "a `{}` line must be one simple command",
            ARM_MARKS.join("`/`")
        ));
    };
    if c.background || !words.iter().any(|w| w == "--address") {
        return Err(
            "a `needs a <arm>` line must be a foreground command with an `--address`".to_string(),
        );
    }
    let check = [("PLIANT_CHECK_ARGS", OsString::from("1"))];
    sh.run(words, &check)?;
    // swap-hal hands the options after `--` to a new `hal --backend <to>`.
    if words.get(1).map(String::as_str) == Some("swap-hal") {
        let to = words
            .iter()
            .position(|w| w == "--to")
            .and_then(|i| words.get(i + 1))
            .ok_or("swap-hal without --to")?;
        let mut hal = vec!["hal".to_string(), "--backend".to_string(), to.clone()];
        if let Some(i) = words.iter().position(|w| w == "--") {
            hal.extend(words[i + 1..].iter().cloned());
        }
        sh.run(&hal, &check)?;
    }
    log.push_str("  (needs a Gen3: checked that it parses)\n");
    Ok(())
}

fn indent(s: &str) -> String {
    s.lines().map(|l| format!("  {l}\n")).collect()
}
