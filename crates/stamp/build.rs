//! Records the commit the binary is built from in `GIT_COMMIT` (12 hex
//! digits, `-dirty` when tracked files differ from it, `unknown` outside a
//! git checkout), so that every result and campaign names the code that
//! made it (`granular_stamp::CODE_VERSION`).

use std::process::Command;

fn git(args: &[&str]) -> Option<String> {
    let out = Command::new("git").args(args).output().ok()?;
    out.status
        .success()
        .then(|| String::from_utf8_lossy(&out.stdout).trim().to_string())
}

fn main() {
    let commit = git(&["rev-parse", "--short=12", "HEAD"]);
    let dirty = git(&["status", "--porcelain", "--untracked-files=no"]).map(|s| !s.is_empty());
    let version = match (commit, dirty) {
        (Some(c), Some(true)) => format!("{c}-dirty"),
        (Some(c), _) => c,
        (None, _) => "unknown".to_string(),
    };
    println!("cargo:rustc-env=GIT_COMMIT={version}");
    // A commit, a checkout or an edit of a tracked source changes it.
    for path in [
        "../../.git/HEAD",
        "../../.git/index",
        "../../.git/refs",
        "../../src",
        "../../crates",
        "../../Cargo.toml",
    ] {
        println!("cargo:rerun-if-changed={path}");
    }
}
