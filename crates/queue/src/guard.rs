//! Guards on what enters from outside: campaign names (which become folder
//! names and appear in Slurm job scripts), upper bounds on the size of a
//! campaign, a run and a scene (checked before anything is allocated or
//! written), and the shortening of long values in messages.

use std::path::{Component, Path, PathBuf};

use granular_physics::run::domain::{DomainGeometry, auto_particle_count};
use granular_physics::run::spec::{ParticleCount, RunSpec};

/// Longest campaign name.
pub const MAX_NAME_CHARS: usize = 64;
/// Most runs one campaign may hold (the paper's matrix is 93).
pub const MAX_RUNS_PER_CAMPAIGN: u64 = 10_000;
/// Most particles of one run (the paper's largest automatic N is a few
/// thousand).
pub const MAX_PARTICLES: u64 = 1_000_000;
/// Most threads of one run.
pub const MAX_THREADS: usize = 1024;
/// Most time steps of one `campaign simulate` scene.
pub const MAX_SCENE_STEPS: f64 = 1e9;
/// Memory one particle of a run needs at most [bytes]: peak RSS grew by
/// 1.3 KiB per particle from N = 1000 to 8000 in the first 12 s of a run
/// (3d stars and 2d crosses, measured); twelvefold for contacts, the
/// checkpoint's copy of the state and the analysis.
pub const BYTES_PER_PARTICLE: u64 = 16 * 1024;
/// Memory of a run besides its particles [bytes].
pub const BYTES_PER_RUN: u64 = 64 * 1024 * 1024;

/// Why a campaign name is refused, or `Ok`: 1 to 64 ASCII letters, digits,
/// `-` and `_`, starting with a letter or digit. Such a name is one plain
/// path component (never `..`, never absolute) and needs no quoting in a
/// shell or a Slurm directive.
pub fn check_name(name: &str) -> Result<(), String> {
    let len = name.chars().count();
    let charset = name
        .chars()
        .all(|c| c.is_ascii_alphanumeric() || c == '-' || c == '_');
    let first = name
        .chars()
        .next()
        .is_some_and(|c| c.is_ascii_alphanumeric());
    if len == 0 {
        return Err("the campaign name is empty: use 1 to 64 letters, digits, '-' and '_'".into());
    }
    if !charset || !first || len > MAX_NAME_CHARS {
        return Err(format!(
            "campaign name {} is not allowed: use 1 to {MAX_NAME_CHARS} ASCII letters, digits, '-' and '_', starting with a letter or digit{}",
            quoted(name, 80),
            if len > MAX_NAME_CHARS {
                format!(" (it has {len} characters)")
            } else {
                String::new()
            }
        ));
    }
    Ok(())
}

/// `base/name`, refused unless `name` is a valid campaign name and the
/// result is a direct child of `base`.
pub fn child_of(base: &Path, name: &str) -> Result<PathBuf, String> {
    check_name(name)?;
    let path = base.join(name);
    let inside = path.strip_prefix(base).is_ok_and(|rest| {
        let mut c = rest.components();
        matches!(c.next(), Some(Component::Normal(_))) && c.next().is_none()
    });
    if !inside {
        return Err(format!(
            "{} would leave {}",
            quoted(&path.display().to_string(), 120),
            base.display()
        ));
    }
    Ok(path)
}

/// A run key as stored: hexadecimal digits only.
pub fn check_run_key(key: &str) -> Result<(), String> {
    if key.is_empty() || key.len() > 128 || !key.chars().all(|c| c.is_ascii_hexdigit()) {
        return Err(format!(
            "run key {} is not hexadecimal: the database was not written by this program",
            quoted(key, 80)
        ));
    }
    Ok(())
}

/// `s` cut to at most `max` characters, with `…` where it was cut.
pub fn cut(s: &str, max: usize) -> String {
    if s.chars().count() <= max {
        return s.to_string();
    }
    let keep: String = s.chars().take(max.saturating_sub(1)).collect();
    format!("{keep}…")
}

/// `s` in double quotes with control characters escaped, cut to `max`
/// characters: safe to show however hostile.
pub fn quoted(s: &str, max: usize) -> String {
    let escaped: String = s.escape_debug().collect();
    format!("\"{}\"", cut(&escaped, max))
}

/// A number for messages: plain where that is short, else scientific with
/// six significant digits.
pub fn num(x: f64) -> String {
    let plain = format!("{x}");
    if plain.len() <= 12 {
        plain
    } else {
        format!("{x:.5e}")
    }
}

/// `text` with every number longer than 16 characters (`1e-300` printed
/// in full) written as [`num`] does.
pub fn tidy_numbers(text: &str) -> String {
    let mut out = String::with_capacity(text.len());
    let mut rest = text;
    while let Some(start) = rest.find(|c: char| c.is_ascii_digit()) {
        out.push_str(&rest[..start]);
        let tail = &rest[start..];
        let end = tail
            .find(|c: char| !(c.is_ascii_digit() || c == '.'))
            .unwrap_or(tail.len());
        let token = &tail[..end];
        match token.parse::<f64>() {
            Ok(x) if token.len() > 16 => out.push_str(&num(x)),
            _ => out.push_str(token),
        }
        rest = &tail[end..];
    }
    out.push_str(rest);
    out
}

/// Threads of one run, refused above [`MAX_THREADS`].
pub fn check_threads(what: &str, threads: usize) -> Result<(), String> {
    if threads == 0 {
        return Err(format!("{what} must be at least 1"));
    }
    if threads > MAX_THREADS {
        return Err(format!(
            "{what} = {threads} is more than {MAX_THREADS} threads for one run: give at most {MAX_THREADS} (this machine has {} cores)",
            cores()
        ));
    }
    Ok(())
}

/// Cores this machine offers the program (1 when the system cannot say).
pub fn cores() -> usize {
    std::thread::available_parallelism()
        .map(|n| n.get())
        .unwrap_or(1)
}

/// Particles of a run (its automatic N resolved), or `None` where the spec
/// is invalid in another way (its own checks say why).
pub fn particle_count(spec: &RunSpec) -> Option<u64> {
    match spec.n {
        ParticleCount::Count(n) => Some(n),
        ParticleCount::Auto => {
            let w = spec.width_over_length();
            if !(w.is_finite() && w > 0.0) {
                return None;
            }
            let t = spec.template().ok()?;
            let g = DomainGeometry::of(spec, &t);
            Some(auto_particle_count(spec, &t, &g))
        }
    }
}

/// Memory a run of `n` particles needs at most [bytes] (an estimate).
pub fn run_memory_bytes(n: u64) -> u64 {
    BYTES_PER_RUN.saturating_add(n.saturating_mul(BYTES_PER_PARTICLE))
}

/// This machine's memory [bytes] (`MemTotal` of /proc/meminfo; tests set
/// `CAMPAIGN_MACHINE_MEMORY`), if known.
pub fn machine_memory_bytes() -> Option<u64> {
    if let Some(v) = std::env::var("CAMPAIGN_MACHINE_MEMORY")
        .ok()
        .and_then(|v| v.parse().ok())
    {
        return Some(v);
    }
    let text = std::fs::read_to_string("/proc/meminfo").ok()?;
    let line = text.lines().find(|l| l.starts_with("MemTotal:"))?;
    let kib: u64 = line.split_whitespace().nth(1)?.parse().ok()?;
    Some(kib * 1024)
}

/// Why a run is too large: more than [`MAX_PARTICLES`] particles, or
/// (with `memory`, where the run is to execute) an estimated memory above
/// this machine's. Empty when it fits. Campaign files are checked without
/// `memory`: they are often submitted on a login node smaller or larger
/// than the nodes the runs go to; `campaign run` checks it.
pub fn run_size_problems(spec: &RunSpec, memory: bool) -> Vec<String> {
    let mut out = Vec::new();
    let Some(n) = particle_count(spec) else {
        return out;
    };
    let auto = matches!(spec.n, ParticleCount::Auto);
    let how = if auto {
        format!(
            " (the automatic N of width_over_length = {})",
            num(spec.width_over_length())
        )
    } else {
        String::new()
    };
    if n > MAX_PARTICLES {
        out.push(format!(
            "N = {n}{how} is more than {MAX_PARTICLES} particles for one run: give a smaller n{}",
            if auto { " or width_over_length" } else { "" }
        ));
        return out;
    }
    let need = run_memory_bytes(n);
    if let Some(have) = machine_memory_bytes().filter(|_| memory)
        && need > have
    {
        out.push(format!(
            "N = {n}{how} needs about {} of memory, this machine has {}: give a smaller n or run it on a larger machine",
            bytes(need),
            bytes(have)
        ));
    }
    out
}

const GIB: f64 = 1024.0 * 1024.0 * 1024.0;

/// `1.2 GiB`, `512 MiB`, `12 KiB`.
pub(crate) fn bytes(b: u64) -> String {
    const MIB: f64 = 1024.0 * 1024.0;
    if b as f64 >= GIB {
        format!("{:.1} GiB", b as f64 / GIB)
    } else if b as f64 >= MIB {
        format!("{:.0} MiB", b as f64 / MIB)
    } else {
        format!("{:.0} KiB", b as f64 / 1024.0)
    }
}

/// Why a scene of `duration` s in steps of `dt` s has too many steps.
pub fn scene_step_problems(dt: f64, duration: f64) -> Option<String> {
    if !(dt.is_finite() && dt > 0.0 && duration.is_finite() && duration >= 0.0) {
        return None; // the scene's own checks name these
    }
    let steps = duration / dt;
    (steps > MAX_SCENE_STEPS).then(|| {
        format!(
            "duration / dt = {} / {} = {} steps, more than {} for one scene: raise dt or shorten duration",
            num(duration),
            num(dt),
            num(steps.round()),
            num(MAX_SCENE_STEPS)
        )
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn names_are_one_safe_path_component() {
        for good in ["paper", "demo-2", "a_b", "X9"] {
            assert!(check_name(good).is_ok(), "{good}");
        }
        for bad in [
            "",
            "../x",
            "..",
            ".",
            "/abs",
            "a/b",
            "a\nb",
            "it's",
            "a\"b",
            "-rf",
            "_x",
            "a b",
            "é",
            &"x".repeat(65),
        ] {
            let err = check_name(bad).unwrap_err();
            assert!(!err.contains('\n'), "{err}");
        }
        assert!(child_of(Path::new("/r"), "../x").is_err());
        assert_eq!(child_of(Path::new("/r"), "x").unwrap(), Path::new("/r/x"));
    }

    #[test]
    fn long_values_are_cut() {
        assert_eq!(cut("abcdef", 4), "abc…");
        assert_eq!(cut("abc", 4), "abc");
        assert_eq!(quoted("a\nb", 10), "\"a\\nb\"");
        assert_eq!(num(1e-300), "1.00000e-300");
        assert_eq!(num(0.75), "0.75");
        let tiny = format!("Ψ = {:.310} is out", 1e-300);
        assert_eq!(tidy_numbers(&tiny), "Ψ = 1.00000e-300 is out");
        assert_eq!(tidy_numbers("N = 12, file:14"), "N = 12, file:14");
    }
}
