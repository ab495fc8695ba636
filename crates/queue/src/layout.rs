//! Where a campaign's run directories live: `runs_dir/<campaign>/<first 16
//! characters of the run key>`, kept inside `runs_dir` whatever the names.
//! The worker creates them; the report and the CLI find runs by them.

use std::path::{Path, PathBuf};

/// The run directory of a claimed run. A campaign name or run key that
/// could leave `runs_dir` (a database written by an older build, or by
/// hand) is replaced by a hash of it, so the path stays inside; workers
/// refuse such runs ([`checked_run_dir`]).
pub fn run_dir(runs_dir: &Path, campaign: &str, run_key: &str) -> PathBuf {
    let safe = |s: &str, ok: bool| {
        if ok {
            s.to_string()
        } else {
            let h = granular_physics::digest::sha256(s.as_bytes());
            format!("invalid-{}", &granular_physics::digest::hex(&h)[..16])
        }
    };
    let campaign = safe(campaign, super::guard::check_name(campaign).is_ok());
    let key = safe(run_key, super::guard::check_run_key(run_key).is_ok());
    runs_dir.join(campaign).join(&key[..key.len().min(16)])
}

/// The run directory, or why the run's campaign name or key cannot name
/// one.
pub fn checked_run_dir(runs_dir: &Path, campaign: &str, run_key: &str) -> Result<PathBuf, String> {
    let campaign_dir = super::guard::child_of(runs_dir, campaign)?;
    super::guard::check_run_key(run_key)?;
    Ok(campaign_dir.join(&run_key[..run_key.len().min(16)]))
}
