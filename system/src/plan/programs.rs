//! The programs a plan runs: the Pliant binaries of the same build, or a
//! program the command line names in place of one.

use std::path::{Path, PathBuf};

use anyhow::{Context, Result, bail};

/// The directory holding the running executable (`pliant`), where the
/// sibling binaries (`sim-plant`, `hal`, `controller`) of the same build live.
pub fn bin_dir() -> std::io::Result<PathBuf> {
    let exe = std::env::current_exe()?;
    Ok(exe.parent().map(Path::to_path_buf).unwrap_or_default())
}

/// Path of a sibling binary, with a clear error when it was not built.
pub fn sibling(name: &str) -> Result<PathBuf> {
    sibling_in(&bin_dir()?, name)
}

/// Path of the binary `name` in `dir` (a build's `target/<profile>`), with
/// a clear error when it was not built.
pub fn sibling_in(dir: &Path, name: &str) -> Result<PathBuf> {
    let p = dir.join(name);
    if !p.exists() {
        bail!(
            "binary '{}' not found next to pliant ({}); build the workspace: cargo build --release --workspace",
            name,
            p.display()
        );
    }
    Ok(p)
}

/// The executable `--controller-cmd` names: a path, or a bare name looked up
/// on PATH as a shell would. Errors name the flag, the value and what is
/// accepted, so a typo stops `pliant up` before any process starts.
pub fn controller_program(cmd: &Path) -> Result<PathBuf> {
    use std::os::unix::fs::PermissionsExt;
    let accepted = "accepted: the path of an executable file, or the name of one on PATH";
    let bare = cmd.components().count() == 1 && !cmd.as_os_str().to_string_lossy().contains('/');
    let path = if bare {
        let on_path = std::env::var_os("PATH")
            .map(|p| {
                std::env::split_paths(&p)
                    .map(|d| d.join(cmd))
                    .collect::<Vec<_>>()
            })
            .unwrap_or_default()
            .into_iter()
            .find(|p| p.is_file());
        match on_path {
            Some(p) => p,
            None => bail!(
                "--controller-cmd {}: no such program on PATH; {accepted}",
                cmd.display()
            ),
        }
    } else {
        cmd.to_path_buf()
    };
    let meta = std::fs::metadata(&path)
        .map_err(|e| anyhow::anyhow!("--controller-cmd {}: {e}; {accepted}", path.display()))?;
    if !meta.is_file() {
        bail!(
            "--controller-cmd {}: not a file; {accepted}",
            path.display()
        );
    }
    let mode = meta.permissions().mode();
    if mode & 0o111 == 0 {
        bail!(
            "--controller-cmd {}: not executable (mode {:o}); {accepted}",
            path.display(),
            mode & 0o7777
        );
    }
    // Absolute, so the supervisor's restarts find it wherever they run.
    Ok(std::fs::canonicalize(&path)?)
}

/// A program given on the command line in place of a Pliant binary (e.g.
/// `pliant up --hal-cmd`): it must exist and be an executable file; the
/// error names the flag and the path.
pub fn check_program(flag: &str, path: &Path) -> Result<PathBuf> {
    use std::os::unix::fs::PermissionsExt;
    let meta = std::fs::metadata(path)
        .with_context(|| format!("{flag} {}: no such program", path.display()))?;
    if !meta.is_file() || meta.permissions().mode() & 0o111 == 0 {
        bail!(
            "{flag} {}: not an executable file (accepted: a program, e.g. a HAL binary built with hal_node::main)",
            path.display()
        );
    }
    Ok(std::path::absolute(path)?)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn controller_cmd_must_name_an_executable_file() {
        use std::os::unix::fs::PermissionsExt;
        let dir = tempfile::tempdir().unwrap();
        let missing = dir.path().join("no-such-law");
        let e = format!("{:#}", controller_program(&missing).unwrap_err());
        assert!(
            e.contains("--controller-cmd") && e.contains("no-such-law"),
            "{e}"
        );
        assert!(e.contains("accepted"), "{e}");

        let e = format!("{:#}", controller_program(dir.path()).unwrap_err());
        assert!(e.contains("not a file"), "{e}");

        let plain = dir.path().join("law.txt");
        std::fs::write(&plain, "not a program").unwrap();
        std::fs::set_permissions(&plain, std::fs::Permissions::from_mode(0o644)).unwrap();
        let e = format!("{:#}", controller_program(&plain).unwrap_err());
        assert!(e.contains("not executable") && e.contains("644"), "{e}");

        std::fs::set_permissions(&plain, std::fs::Permissions::from_mode(0o755)).unwrap();
        assert_eq!(
            controller_program(&plain).unwrap(),
            std::fs::canonicalize(&plain).unwrap()
        );

        let e = format!(
            "{:#}",
            controller_program(Path::new("pliant-no-such-law-xyz")).unwrap_err()
        );
        assert!(e.contains("on PATH"), "{e}");
        // `sh` is on every PATH this runs on.
        assert!(controller_program(Path::new("sh")).unwrap().is_absolute());
    }
}
