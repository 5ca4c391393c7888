use std::path::PathBuf;

/// The directory with the workspace's binaries (`target/<profile>`), found
/// from the test executable (`target/<profile>/deps/<test>`).
/// `CARGO_BIN_EXE_*` covers only a package's own binaries, so it is no help
/// for another package's.
pub fn bin_dir() -> PathBuf {
    let exe = std::env::current_exe().expect("test executable path");
    let deps = exe.parent().expect("deps dir");
    deps.parent().expect("profile dir").to_path_buf()
}

/// Path of the workspace binary `name`; panics naming the command that
/// builds it if it is absent.
pub fn bin(name: &str) -> PathBuf {
    let p = bin_dir().join(name);
    assert!(
        p.exists(),
        "binary {} not built; run `cargo test --workspace` (it builds every binary) \
         or `cargo build --workspace` first",
        p.display()
    );
    p
}
