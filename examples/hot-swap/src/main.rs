//! Drives a hot swap of the HAL from code while the controller runs, with
//! nothing but the `wire` crate: it asks the supervising `pliant up` (the
//! `pliant/<robot>/tools/supervisor` service) for a new HAL, the way
//! `pliant swap-hal` does, then follows the controller's status and the
//! sensor stream until the controller has answered the new HAL for a while.
//!
//! ```text
//! hot-swap [--ns NAME] [--to BACKEND] [--settle N] [--timeout S] [--iceoryx2-prefix PREFIX] [-- HAL_ARGS...]
//! ```
//! Prints `old_hal=… new_hal=… controller=running …` on success.

#![forbid(unsafe_code)]

use std::process::ExitCode;
use std::time::{Duration, Instant};

use wire::ipc::{self, Receiver, Sender};
use wire::service::{self, Buffer, Namespace};
use wire::{ControllerState, Sensors, Status, SupervisorRequest};

const USAGE: &str = "usage: hot-swap [--ns NAME] [--to BACKEND] [--settle N] [--timeout S] [--iceoryx2-prefix PREFIX] [-- HAL_ARGS...]";

/// What the command line asked for.
struct Args {
    ns: String,
    prefix: Option<String>,
    backend: String,
    settle: u64,
    timeout: Duration,
    hal_args: Vec<String>,
}

fn number(flag: &str, v: &str, range: std::ops::RangeInclusive<u64>) -> Result<u64, String> {
    v.parse().ok().filter(|n| range.contains(n)).ok_or(format!(
        "{flag} {v:?}: an integer in {}..={} is accepted",
        range.start(),
        range.end()
    ))
}

fn parse() -> Result<Args, String> {
    let mut a = Args {
        ns: "gen3".into(),
        prefix: std::env::var("PLIANT_IOX2_PREFIX").ok(),
        backend: "sim".into(),
        settle: 50,
        timeout: Duration::from_secs(20),
        hal_args: Vec::new(),
    };
    let mut it = std::env::args().skip(1);
    while let Some(flag) = it.next() {
        let mut value = || {
            it.next()
                .ok_or_else(|| format!("{flag} needs a value\n{USAGE}"))
        };
        match flag.as_str() {
            "--ns" => a.ns = value()?,
            "--iceoryx2-prefix" => a.prefix = Some(value()?),
            "--to" => a.backend = value()?,
            "--settle" => a.settle = number("--settle", &value()?, 1..=100_000)?,
            "--timeout" => {
                a.timeout = Duration::from_secs(number("--timeout", &value()?, 1..=3600)?)
            }
            "--" => a.hal_args = it.by_ref().collect(),
            "-h" | "--help" => return Err(USAGE.into()),
            other => return Err(format!("unknown argument {other:?}\n{USAGE}")),
        }
    }
    Ok(a)
}

fn err(e: impl std::fmt::Display) -> String {
    e.to_string()
}

// Long because the example reads as one script a lab copies: connect,
// request the swap, wait for the handover, report.
fn run(a: Args) -> Result<(), String> {
    let robot = Namespace::new(&a.ns).map_err(|e| format!("--ns: {e}"))?;
    let mut config = ipc::config(None).map_err(err)?;
    if let Some(p) = &a.prefix {
        ipc::set_prefix(&mut config, p).map_err(|e| format!("--iceoryx2-prefix: {e}"))?;
    }
    let node = ipc::open_node("hot-swap", &config).map_err(err)?;
    let status =
        Receiver::<Status>::create(&node, &service::status(&robot), Buffer::All).map_err(err)?;
    let sensors =
        Receiver::<Sensors>::create(&node, &service::sensors(&robot), Buffer::All).map_err(err)?;
    let end = Instant::now() + a.timeout;
    let late = |what: &str| {
        format!(
            "{what} within {:?} (namespace '{}', prefix {:?})",
            a.timeout,
            a.ns,
            a.prefix.as_deref().unwrap_or("iceoryx2 default")
        )
    };

    // The HAL the controller follows now: every status names it.
    let old = loop {
        if let Some(s) = status
            .recv_timeout(Duration::from_millis(20))
            .map_err(err)?
            && s.hal_instance_id != 0
        {
            break s.hal_instance_id;
        }
        if Instant::now() > end {
            return Err(late("no controller following a HAL"));
        }
    };

    // A supervising `pliant up` subscribes to the request service.
    let tx =
        Sender::<SupervisorRequest>::create(&node, &service::supervisor(&robot)).map_err(err)?;
    while tx.subscriber_count() == 0 {
        if Instant::now() > end {
            return Err(late(
                "no supervising `pliant up` (start the system with `pliant up`)",
            ));
        }
        std::thread::sleep(Duration::from_millis(10));
    }
    let mut req = SupervisorRequest::swap_hal(&a.backend, &a.hal_args, old)
        .map_err(|e| format!("--to / HAL arguments: {e}"))?;
    req.seq = wire::monotonic_ns();
    req.stamp_ns = req.seq;
    tx.send(&req).map_err(err)?;
    let mut sent = Instant::now();
    eprintln!(
        "hot-swap: asked pliant up for a new {} HAL to replace 0x{old:016x}",
        a.backend
    );

    // Follow the controller until it has answered the new HAL `settle`
    // times; re-send the request (same seq: served once) until the new HAL
    // shows, as a send reaches only subscribers already connected.
    let mut new = 0u64;
    let mut new_statuses = 0u64;
    let mut new_sensors = 0u64;
    let mut not_running = 0u64;
    let mut last: Option<Status> = None;
    while new_statuses < a.settle {
        status.drain_events().map_err(err)?;
        while let Some(s) = status.take_next().map_err(err)? {
            if !matches!(s.controller_state(), Ok(ControllerState::Running)) {
                not_running += 1;
            }
            if s.hal_instance_id != old && s.hal_instance_id != 0 {
                new = s.hal_instance_id;
                new_statuses += 1;
            }
            last = Some(s);
        }
        while let Some(s) = sensors.take_next().map_err(err)? {
            if s.hal_instance_id != old && s.hal_instance_id != 0 {
                new_sensors += 1;
            }
        }
        if new == 0 && sent.elapsed() >= Duration::from_millis(100) {
            tx.send(&req).map_err(err)?;
            sent = Instant::now();
        }
        if Instant::now() > end {
            return Err(late(&format!(
                "the swap from HAL 0x{old:016x} did not complete ({new_statuses} statuses for a new HAL)"
            )));
        }
        status.wait_event(Duration::from_millis(5)).map_err(err)?;
    }
    let last = last.expect("a status was seen");
    let running = matches!(last.controller_state(), Ok(ControllerState::Running));
    println!(
        "old_hal=0x{old:016x} new_hal=0x{new:016x} controller={} status_hal=0x{:016x} statuses_new_hal={new_statuses} sensors_new_hal={new_sensors} statuses_not_running={not_running}",
        if running { "running" } else { "not_running" },
        last.hal_instance_id
    );
    if !running {
        return Err(format!(
            "the controller is in state {:?} after the swap",
            last.controller_state()
        ));
    }
    Ok(())
}

fn main() -> ExitCode {
    match parse().and_then(run) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("hot-swap: error: {e}");
            ExitCode::from(1)
        }
    }
}
