//! The layers hold: `cargo tree` (normal dependencies, the lock file as
//! committed, no network) of each crate shows nothing from a layer above
//! it. The wire contract is what every process and every outside client
//! links, so it must not drag in the Kortex protocol (prost), a command
//! line parser (clap), an application error type (anyhow) or any other
//! Pliant crate; the algorithm libraries (model, control law, plant) must
//! not drag in IPC or their binaries' dependencies; the robot packages
//! (`robots`) are data every layer reads, so they depend on no Pliant crate
//! and on nothing heavy; a production HAL backend (`hal-kortex`) links no
//! physics, which only its emulator (a bridge) embeds.

use std::collections::BTreeSet;
use std::path::Path;
use std::process::Command;

/// The package names in the normal-dependency tree of `package` (itself
/// included), as `cargo tree` prints them.
fn tree(package: &str) -> BTreeSet<String> {
    let workspace = Path::new(env!("CARGO_MANIFEST_DIR")).parent().unwrap();
    let out = Command::new(env!("CARGO"))
        .args([
            "tree",
            "--offline",
            "--locked",
            "--edges",
            "normal",
            "--prefix",
            "none",
            "--format",
            "{p}",
            "--package",
            package,
        ])
        .current_dir(workspace)
        .output()
        .expect("cargo tree runs");
    assert!(
        out.status.success(),
        "cargo tree -p {package} failed: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    String::from_utf8(out.stdout)
        .expect("utf-8")
        .lines()
        .filter_map(|l| l.split_whitespace().next())
        .map(str::to_owned)
        .collect()
}

fn assert_none_of(package: &str, forbidden: &[&str]) {
    let deps = tree(package);
    assert!(
        deps.contains(package),
        "cargo tree -p {package} printed {deps:?}"
    );
    let found: Vec<_> = forbidden.iter().filter(|f| deps.contains(**f)).collect();
    assert!(
        found.is_empty(),
        "{package} depends (normal edges) on {found:?}; its tree: {deps:?}"
    );
}

const OURS_ABOVE_WIRE: &[&str] = &[
    "hal",
    "hal-kortex",
    "kortex-emulator",
    "hal-franka",
    "franka-emulator",
    "node",
    "model",
    "controller",
    "sim-plant",
    "tools",
    "hal-node",
    "controller-node",
    "sim-plant-node",
    "recording",
    "system",
    "robot-init",
    "latency",
];

#[test]
fn wire_links_iceoryx2_and_small_crates_only() {
    // (toml is not on the list: iceoryx2 itself reads its config file with it.)
    let mut forbidden = vec!["prost", "clap", "anyhow", "nalgebra", "urdf-rs"];
    forbidden.extend_from_slice(OURS_ABOVE_WIRE);
    assert_none_of("wire", &forbidden);
    assert!(
        tree("wire").contains("iceoryx2"),
        "the contract is built on iceoryx2"
    );
}

#[test]
fn algorithm_libraries_are_free_of_ipc_and_binary_dependencies() {
    let forbidden = ["iceoryx2", "wire", "hal", "node", "prost", "clap", "anyhow"];
    for package in ["model", "controller", "sim-plant"] {
        assert_none_of(package, &forbidden);
    }
}

#[test]
fn robot_packages_are_data_below_every_layer() {
    let mut forbidden = vec![
        "iceoryx2", "wire", "prost", "clap", "anyhow", "nalgebra", "urdf-rs",
    ];
    forbidden.extend_from_slice(OURS_ABOVE_WIRE);
    assert_none_of("robots", &forbidden);
    for package in ["model", "controller", "sim-plant", "hal", "node"] {
        assert!(
            tree(package).contains("robots"),
            "{package} reads its defaults from the robot packages"
        );
    }
}

#[test]
fn robot_init_sits_on_the_model_and_the_plant_only() {
    // URDF → package is arithmetic on the model and the plant's stability
    // check; the loader that validates the result is handed in by `pliant`.
    assert_none_of(
        "robot-init",
        &[
            "system",
            "tools",
            "controller",
            "node",
            "hal",
            "hal-node",
            "controller-node",
            "sim-plant-node",
            "clap",
        ],
    );
    let deps = tree("robot-init");
    assert!(
        deps.contains("model") && deps.contains("sim-plant") && deps.contains("robots"),
        "{deps:?}"
    );
}

#[test]
fn hal_does_not_link_the_kortex_backend() {
    assert_none_of(
        "hal",
        &[
            "prost",
            "hal-kortex",
            "hal-franka",
            "controller",
            "sim-plant",
            "anyhow",
        ],
    );
}

#[test]
fn the_kortex_backend_links_hal_and_wire_and_no_physics() {
    // Of ours, a production backend links `hal` and `wire` (and what `hal`
    // links: `node`, `robots`); the emulator and its plant are a bridge.
    let mut forbidden: Vec<&str> = OURS_ABOVE_WIRE
        .iter()
        .copied()
        .filter(|c| !["hal", "node", "hal-kortex"].contains(c))
        .collect();
    forbidden.push("system");
    assert_none_of("hal-kortex", &forbidden);
    let deps = tree("hal-kortex");
    assert!(
        deps.contains("hal") && deps.contains("wire") && deps.contains("prost"),
        "the backend speaks the Kortex protocol to the HAL loop: {deps:?}"
    );
    // The `hal` process carries the production backends only.
    assert_none_of("hal-node", &["sim-plant", "kortex-emulator", "controller"]);
    // The emulator is where the physics meet the protocol.
    let emulator = tree("kortex-emulator");
    assert!(
        emulator.contains("hal-kortex") && emulator.contains("sim-plant"),
        "the emulator serves hal-kortex's protocol with the plant: {emulator:?}"
    );
}

#[test]
fn the_franka_backend_links_hal_and_wire_and_no_physics() {
    let mut forbidden: Vec<&str> = OURS_ABOVE_WIRE
        .iter()
        .copied()
        .filter(|c| !["hal", "node", "hal-franka"].contains(c))
        .collect();
    forbidden.push("system");
    assert_none_of("hal-franka", &forbidden);
    let deps = tree("hal-franka");
    assert!(
        deps.contains("hal") && deps.contains("wire"),
        "the backend speaks Franka's protocol to the HAL loop: {deps:?}"
    );
    assert_none_of("hal-node", &["franka-emulator"]);
    let emulator = tree("franka-emulator");
    assert!(
        emulator.contains("hal-franka") && emulator.contains("sim-plant"),
        "the emulator serves hal-franka's protocol with the plant: {emulator:?}"
    );
}

#[test]
fn examples_link_the_wire_contract_only_and_test_support_stays_a_dev_dependency() {
    let mut forbidden = vec!["clap", "anyhow", "prost", "test-support"];
    forbidden.extend_from_slice(OURS_ABOVE_WIRE);
    for package in ["raw-subscriber", "hot-swap"] {
        assert_none_of(package, &forbidden);
        assert!(
            tree(package).contains("wire"),
            "{package} uses the contract"
        );
    }
    // Every crate can take the harness as a dev-dependency: it sits on wire.
    assert_none_of("test-support", OURS_ABOVE_WIRE);
    for package in OURS_ABOVE_WIRE.iter().chain(&["wire"]) {
        assert_none_of(package, &["test-support"]);
    }
}

#[test]
fn latency_measures_from_the_wire_without_the_processes_or_the_tools() {
    // The latency tool reads the samples' own stamps: a library on the wire
    // contract and the node helpers only, so that a lab's own tool measures
    // the same way without the command's plotting, its live view or the
    // system's loader (and it builds beside the processes, not after them).
    assert_none_of("latency", &["tools", "system", "plotters", "foxglove"]);
    assert!(tree("latency").contains("wire"));
}

#[test]
fn the_loop_processes_write_mcap_without_the_tools() {
    // The black box: the HAL and controller processes link the recording
    // library, never the `pliant` command's crate (nor its plotting).
    for package in ["hal-node", "controller-node"] {
        assert_none_of(package, &["tools", "plotters"]);
        assert!(
            tree(package).contains("recording"),
            "{package} writes its black box"
        );
    }
    assert_none_of(
        "recording",
        &[
            "tools",
            "hal",
            "node",
            "model",
            "controller",
            "sim-plant",
            "hal-node",
            "controller-node",
        ],
    );
}
