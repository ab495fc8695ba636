//! A host's calibration (`campaign calibrate`): the particle-step rates of
//! small settled scenes of spheres, crosses and stars on 1 and 2 threads,
//! as JSON, one file per host: beside a SQLite database
//! (`calibration/HOST.json` in its directory) or in the user's cache
//! directory (`$XDG_CACHE_HOME/granular-campaign/calibration/HOST.json`,
//! `~/.cache/…` without it). Read in that order.

use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use super::store::DbLocation;
use granular_physics::geometry::ShapeKind;

/// One measured rate.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct CalibratedRate {
    pub shape: ShapeKind,
    /// Threads of each scene.
    pub threads: usize,
    /// Scenes stepped at once (as the pool runs `cores / threads` runs).
    pub runs_at_once: usize,
    /// Particles of the scene.
    pub particles: usize,
    /// Whether the scene came to rest before it was timed (else its
    /// settling was cut at `SETTLE_WALL_S`).
    #[serde(default)]
    pub settled: bool,
    /// Steps timed.
    pub steps: u64,
    /// Wall time of those steps [s] (the slowest of the scenes at once).
    pub seconds: f64,
    /// Particle-steps per second of one scene [1/s].
    pub particle_steps_per_s: f64,
}

/// A host's calibration.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Calibration {
    pub host: String,
    /// When it was measured (UTC, `YYYY-MM-DD HH:MM:SS UTC`).
    pub measured: String,
    /// The same as Unix ms.
    pub measured_ms: i64,
    /// `CODE_VERSION` of the binary that measured it.
    pub code_version: String,
    pub rates: Vec<CalibratedRate>,
}

impl Calibration {
    /// The rate of `shape` on `threads` threads; more than two threads
    /// count as two (the most it measures).
    pub fn rate(&self, shape: ShapeKind, threads: usize) -> Option<f64> {
        let threads = threads.clamp(1, 2);
        self.rates
            .iter()
            .find(|r| r.shape == shape && r.threads == threads)
            .map(|r| r.particle_steps_per_s)
            .filter(|r| r.is_finite() && *r > 0.0)
    }
}

/// The calibration file of `host` beside the SQLite database `db`; `None`
/// for PostgreSQL.
pub fn beside_db(db: &DbLocation, host: &str) -> Option<PathBuf> {
    match db {
        DbLocation::Sqlite(path) => Some(
            path.parent()
                .filter(|p| !p.as_os_str().is_empty())
                .unwrap_or(Path::new("."))
                .join("calibration")
                .join(format!("{host}.json")),
        ),
        DbLocation::Postgres(_) => None,
    }
}

/// The calibration file of `host` in the user's cache directory, if there
/// is one (`XDG_CACHE_HOME`, else `HOME/.cache`).
pub fn in_cache(host: &str) -> Option<PathBuf> {
    let env = |k: &str| std::env::var_os(k).filter(|v| !v.is_empty());
    let cache = env("XDG_CACHE_HOME")
        .map(PathBuf::from)
        .or_else(|| env("HOME").map(|h| PathBuf::from(h).join(".cache")))?;
    Some(
        cache
            .join("granular-campaign")
            .join("calibration")
            .join(format!("{host}.json")),
    )
}

/// The calibration of `host`, from beside `db` or else the cache, with its
/// file; a file that does not read, or is another host's, is passed over
/// with a warning naming it.
pub fn load(db: Option<&DbLocation>, host: &str) -> Option<(Calibration, String)> {
    let files = db
        .and_then(|db| beside_db(db, host))
        .into_iter()
        .chain(in_cache(host));
    for file in files {
        let Ok(text) = std::fs::read_to_string(&file) else {
            continue;
        };
        match serde_json::from_str::<Calibration>(&text) {
            Ok(c) if c.host == host => return Some((c, file.display().to_string())),
            Ok(c) => tracing::warn!(
                "{} is the calibration of {}, not of {host}: passed over (run `campaign calibrate` here)",
                file.display(),
                c.host
            ),
            Err(e) => tracing::warn!(
                "{} does not read as a calibration ({e}): passed over (run `campaign calibrate` again)",
                file.display()
            ),
        }
    }
    None
}

/// Write `c` to `file` (creating its directory), atomically.
pub fn save(c: &Calibration, file: &Path) -> std::io::Result<()> {
    if let Some(dir) = file.parent() {
        std::fs::create_dir_all(dir)?;
    }
    let bytes = serde_json::to_vec_pretty(c).map_err(std::io::Error::other)?;
    granular_physics::atomic_file::write_bytes_atomically(file, &bytes)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn calibration(host: &str) -> Calibration {
        Calibration {
            host: host.into(),
            measured: "2026-12-20 10:00:00 UTC".into(),
            measured_ms: 0,
            code_version: "test".into(),
            rates: vec![CalibratedRate {
                shape: ShapeKind::Star,
                threads: 2,
                runs_at_once: 1,
                particles: 300,
                settled: true,
                steps: 1000,
                seconds: 0.5,
                particle_steps_per_s: 6e5,
            }],
        }
    }

    /// Beside the database first; another host's file is passed over.
    #[test]
    fn beside_the_database_and_only_this_hosts() {
        let dir = std::env::temp_dir().join(format!("gc-calibration-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        let db = DbLocation::Sqlite(dir.join("c.db"));
        let file = beside_db(&db, "here").unwrap();
        assert_eq!(file, dir.join("calibration").join("here.json"));
        save(&calibration("here"), &file).unwrap();
        let (c, from) = load(Some(&db), "here").unwrap();
        assert_eq!(c, calibration("here"));
        assert_eq!(from, file.display().to_string());
        assert_eq!(c.rate(ShapeKind::Star, 8), Some(6e5));
        assert_eq!(c.rate(ShapeKind::Star, 1), None);
        save(&calibration("elsewhere"), &beside_db(&db, "there").unwrap()).unwrap();
        // (The cache directory may hold a real calibration of "there".)
        assert!(
            load(Some(&db), "there")
                .is_none_or(|(_, f)| f != dir.join("calibration/there.json").display().to_string())
        );
        assert_eq!(
            beside_db(&DbLocation::Postgres("postgres://h/db".into()), "here"),
            None
        );
        let _ = std::fs::remove_dir_all(&dir);
    }
}
