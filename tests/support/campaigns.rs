//! The small campaign files the tests submit, written into a test's
//! scratch folder.

use std::path::{Path, PathBuf};

/// Write `text` to `dir/file` and return the path.
pub fn write_file(dir: &Path, file: &str, text: &str) -> PathBuf {
    let path = dir.join(file);
    std::fs::write(&path, text).unwrap();
    path
}

/// Runs of three spheres in a 2d box 3 d wide, compressed to 1 N: each is a
/// few tenths of a second of work. `extra` lands in `[defaults]`.
pub fn spheres_campaign(dir: &Path, name: &str, seeds: usize, extra: &str) -> PathBuf {
    write_file(
        dir,
        &format!("{name}.toml"),
        &format!(
            "name = \"{name}\"\nseeds = {seeds}\nmax_attempts = 2\nthreads_per_run = 1\n[defaults]\nn = 3\nwidth_over_length = 3.0\ntarget_force = 1.0\nsettle = \"early-stop\"\nsettle_tolerance = 1e-7\n{extra}\n[[domain]]\ndomain = \"2d\"\nshape = \"sphere\"\npsi = [1.0]\n"
        ),
    )
}

/// One run of 16 stars that lasts a few seconds (the paper's settling
/// rule), for workers that checkpoint it often and are killed under it.
pub fn slow_stars_campaign(dir: &Path, name: &str, max_attempts: u32) -> PathBuf {
    write_file(
        dir,
        &format!("{name}.toml"),
        &format!(
            "name = \"{name}\"\nseeds = 1\nmax_attempts = {max_attempts}\nthreads_per_run = 1\n[defaults]\nwidth_over_length = 3.0\ndt = 5e-6\nsettle = \"paper\"\nn = 16\ntarget_force = 10.0\n[[domain]]\ndomain = \"3d\"\npsi = [0.75]\n"
        ),
    )
}

/// A tiny campaign of three runs: 2D crosses at two Ψ and 3D stars at one,
/// 16 particles each (a few seconds per run).
pub const TINY_MIXED: &str = r#"name = "tiny"
seeds = 1
max_attempts = 1
threads_per_run = 1

[defaults]
n = 16
width_over_length = 3.0
target_force = 10.0
dt = 2.5e-6
settle = "early-stop"
settle_tolerance = 1e-8

[[domain]]
domain = "2d"
shape = "cross"
psi = [0.96, 0.754]

[[domain]]
domain = "3d"
psi = [0.86]
"#;

/// `dir/tiny.toml` holding `text`, and the database path `dir/c.db`.
pub fn tiny_campaign_file(dir: &Path, text: &str) -> (PathBuf, PathBuf) {
    (write_file(dir, "tiny.toml", text), dir.join("c.db"))
}
