//! Campaign files (`campaigns/*.toml`): a name, defaults for every
//! `RunSpec` field, domain blocks with their shape, Ψ list and N, seeds.
//! Expansion gives one `RunSpec` per domain × Ψ × seed. Validation reports
//! every problem at once, each with file, line and key, and the fix.

use std::collections::BTreeSet;
use std::path::{Path, PathBuf};

use serde::Deserialize;
use toml::de::{DeTable, DeValue};

use super::guard;
use super::per_spec::{PerSpec, Resolved};
use granular_physics::digest::{hex, sha256};
use granular_physics::run::spec::RunSpec;

/// Seeds: a count (1..=count) or an explicit list.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(untagged)]
pub enum Seeds {
    Count(u64),
    List(Vec<u64>),
}

/// N of a domain block: one value for every Ψ, or one per Ψ.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(untagged)]
pub enum BlockCount {
    // Tried first: a plain value would also match `One`.
    PerPsi(Vec<toml::Value>),
    One(toml::Value),
}

#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
struct CampaignFile {
    name: String,
    #[serde(default)]
    description: Option<String>,
    seeds: Seeds,
    #[serde(default = "three")]
    max_attempts: u32,
    /// Attempts ended by the death of their worker (lease expired) before
    /// the run is failed: they do not count against max_attempts.
    #[serde(default = "ten")]
    max_worker_deaths: u32,
    #[serde(default = "two")]
    threads_per_run: usize,
    #[serde(default)]
    defaults: toml::Table,
    #[serde(rename = "domain")]
    domains: Vec<DomainBlock>,
}

fn three() -> u32 {
    3
}
fn ten() -> u32 {
    10
}
fn two() -> usize {
    2
}

#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
struct DomainBlock {
    domain: toml::Value,
    #[serde(default)]
    shape: Option<toml::Value>,
    psi: Vec<f64>,
    #[serde(default)]
    n: Option<BlockCount>,
    #[serde(default)]
    overrides: toml::Table,
}

/// A validated, expanded campaign.
#[derive(Debug, Clone, PartialEq)]
pub struct Campaign {
    pub name: String,
    pub description: Option<String>,
    pub max_attempts: u32,
    /// Worker deaths (expired leases) a run may cause before it is failed.
    pub max_worker_deaths: u32,
    pub threads_per_run: usize,
    /// The file as submitted.
    pub source: String,
    /// SHA-256 (hex) of the submitted text.
    pub source_hash: String,
    pub runs: Vec<PlannedRun>,
}

/// One run of a campaign.
#[derive(Debug, Clone, PartialEq)]
pub struct PlannedRun {
    /// Hash (hex) of the canonical RunSpec: the run's identity.
    pub key: String,
    pub spec: RunSpec,
}

/// Every problem found in a campaign file.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("{} problem{} in the campaign file; nothing was written:\n  {}", .0.len(), if .0.len() == 1 { "" } else { "s" }, .0.join("\n  "))]
pub struct CampaignErrors(pub Vec<String>);

/// The run key of a spec: SHA-256 of its canonical JSON.
pub fn run_key(spec: &RunSpec) -> String {
    hex(&sha256(&spec.canonical_json()))
}

/// The run key of a spec from its resolved form (`spec.resolved()`):
/// [`run_key`] without resolving again.
fn resolved_key(resolved: &RunSpec) -> String {
    // Serialising plain data to JSON cannot fail.
    hex(&sha256(
        &serde_json::to_vec(resolved).expect("RunSpec serialises"),
    ))
}

/// Read, validate and expand a campaign file.
pub fn load_campaign(path: &Path) -> Result<Campaign, CampaignErrors> {
    let text = std::fs::read_to_string(path)
        .map_err(|e| CampaignErrors(vec![format!("{}: cannot read: {e}", path.display())]))?;
    parse_campaign(&text, path)
}

/// Validate and expand campaign text (`path` only names it in messages).
pub fn parse_campaign(text: &str, path: &Path) -> Result<Campaign, CampaignErrors> {
    let file: CampaignFile = toml::from_str(text).map_err(|e| {
        CampaignErrors(vec![format!(
            "{}: {}",
            path.display(),
            one_line(&e.to_string())
        )])
    })?;
    let locate = Locator::new(text, path);
    let mut problems = Vec::new();
    check_header(&file, &locate, &mut problems);
    let mut seeds = seed_list(&file.seeds, &locate, &mut problems);
    let psis: usize = file.domains.iter().map(|d| d.psi.len()).sum();
    if (seeds.len() as u64).saturating_mul(psis as u64) > guard::MAX_RUNS_PER_CAMPAIGN {
        seeds.clear(); // check_header says why; expand nothing
    }
    let mut runs = Vec::new();
    let mut seen = BTreeSet::new();
    // The seeds of one Ψ share their checks and resolved spec.
    let mut checks = PerSpec::new();
    let mut resolved = Resolved::new();
    for (b, block) in file.domains.iter().enumerate() {
        for (k, psi) in block.psi.iter().enumerate() {
            let n = block_count(block, k, b, &locate, &mut problems);
            for &seed in &seeds {
                let table = merged_table(&file.defaults, block, *psi, seed, n.clone());
                match table.try_into::<RunSpec>() {
                    Err(e) => {
                        problems.push(format!(
                            "{}: domain[{b}]: {} (check [defaults] and [domain.overrides])",
                            locate.at(&["domain".into(), b.into()]),
                            one_line(&e.to_string())
                        ));
                    }
                    Ok(spec) => {
                        let found = checks.get(&spec, |spec| {
                            let mut found = spec.problems();
                            if found.is_empty() {
                                found = guard::run_size_problems(spec, false);
                            }
                            found
                        });
                        for p in found {
                            problems.push(format!(
                                "{}: domain[{b}].psi[{k}] = {} (seed {seed}): {p}",
                                locate.at(&["domain".into(), b.into(), "psi".into(), k.into()]),
                                guard::num(*psi)
                            ));
                        }
                        let key = resolved_key(&resolved.of(&spec));
                        if !seen.insert(key.clone()) {
                            problems.push(format!(
                                "{}: domain[{b}].psi[{k}] = {} (seed {seed}) repeats a run already in the campaign: remove the duplicate",
                                locate.at(&["domain".into(), b.into(), "psi".into(), k.into()]),
                                guard::num(*psi)
                            ));
                        }
                        runs.push(PlannedRun { key, spec });
                    }
                }
            }
        }
    }
    dedup_messages(&mut problems);
    if !problems.is_empty() {
        return Err(CampaignErrors(problems));
    }
    Ok(Campaign {
        name: file.name,
        description: file.description,
        max_attempts: file.max_attempts,
        max_worker_deaths: file.max_worker_deaths,
        threads_per_run: file.threads_per_run,
        source: text.to_string(),
        source_hash: hex(&sha256(text.as_bytes())),
        runs,
    })
}

/// The spec of a run that campaign `text` does not list: Ψ `psi` and seed
/// `seed` in the block of `domain` and `shape` (of several such blocks,
/// the one with the Ψ nearest to `psi`), with that block's defaults and
/// overrides, as if its Ψ list held `psi` (`campaign refine`).
pub fn spec_beside(
    text: &str,
    domain: granular_physics::geometry::Domain,
    shape: granular_physics::geometry::ShapeKind,
    psi: f64,
    seed: u64,
) -> Result<RunSpec, String> {
    let file: CampaignFile = toml::from_str(text).map_err(|e| {
        format!(
            "the campaign's file does not parse: {}",
            one_line(&e.to_string())
        )
    })?;
    let block_spec = |block: &DomainBlock, psi: f64, n: Option<toml::Value>| {
        merged_table(&file.defaults, block, psi, seed, n)
            .try_into::<RunSpec>()
            .map_err(|e| one_line(&e.to_string()))
    };
    let nearest = file
        .domains
        .iter()
        .filter(|b| {
            b.psi.first().is_some_and(|&p| {
                block_spec(b, p, None).is_ok_and(|s| s.domain == domain && s.shape() == shape)
            })
        })
        .min_by(|a, b| {
            let gap = |blk: &DomainBlock| {
                blk.psi
                    .iter()
                    .map(|p| (p - psi).abs())
                    .fold(f64::INFINITY, f64::min)
            };
            gap(a).total_cmp(&gap(b))
        })
        .ok_or_else(|| format!("the campaign has no {domain} {shape} block"))?;
    let n = match &nearest.n {
        None => None,
        Some(BlockCount::One(v)) => Some(v.clone()),
        Some(BlockCount::PerPsi(list)) => {
            let at = nearest.psi.iter().position(|p| (p - psi).abs() < 1e-9);
            match at.and_then(|k| list.get(k)) {
                Some(v) => Some(v.clone()),
                None => {
                    return Err(format!(
                        "the {domain} {shape} block gives one N per Ψ, so a new Ψ = {psi} has none: give the block a single n (or n = \"auto\") and submit it again"
                    ));
                }
            }
        }
    };
    let spec = block_spec(nearest, psi, n)?;
    let mut problems = spec.problems();
    if problems.is_empty() {
        problems = guard::run_size_problems(&spec, false);
    }
    if problems.is_empty() {
        Ok(spec)
    } else {
        Err(format!("Ψ = {psi}, seed {seed}: {}", problems.join("; ")))
    }
}

/// A problem repeated for every seed is reported once.
fn dedup_messages(problems: &mut Vec<String>) {
    let mut seen = BTreeSet::new();
    problems.retain(|p| seen.insert(strip_seed(p)));
}

fn strip_seed(p: &str) -> String {
    match (p.find(" (seed "), p.find("): ")) {
        (Some(a), Some(b)) if b > a => format!("{}{}", &p[..a], &p[b + 1..]),
        _ => p.to_string(),
    }
}

fn one_line(s: &str) -> String {
    s.split_whitespace().collect::<Vec<_>>().join(" ")
}

fn check_header(file: &CampaignFile, locate: &Locator, problems: &mut Vec<String>) {
    if let Err(e) = guard::check_name(&file.name) {
        problems.push(format!("{}: name: {e}", locate.at(&["name".into()])));
    }
    if let Err(e) = guard::check_threads("threads_per_run", file.threads_per_run)
        && file.threads_per_run != 0
    {
        problems.push(format!("{}: {e}", locate.at(&["threads_per_run".into()])));
    }
    let seeds = match &file.seeds {
        Seeds::Count(n) => *n,
        Seeds::List(v) => v.len() as u64,
    };
    let psis: u64 = file.domains.iter().map(|d| d.psi.len() as u64).sum();
    let runs = seeds.saturating_mul(psis);
    if runs > guard::MAX_RUNS_PER_CAMPAIGN {
        problems.push(format!(
            "{}: seeds = {seeds} × {psis} Ψ values = {runs} runs, more than {} for one campaign: use fewer seeds or split the campaign",
            locate.at(&["seeds".into()]),
            guard::MAX_RUNS_PER_CAMPAIGN
        ));
    }
    if file.max_attempts == 0 {
        problems.push(format!(
            "{}: max_attempts = 0: a run needs at least 1 attempt",
            locate.at(&["max_attempts".into()])
        ));
    }
    if file.max_worker_deaths == 0 {
        problems.push(format!(
            "{}: max_worker_deaths = 0: allow at least 1 (a run is resumed after its worker dies)",
            locate.at(&["max_worker_deaths".into()])
        ));
    }
    if file.threads_per_run == 0 {
        problems.push(format!(
            "{}: threads_per_run = 0: give at least 1",
            locate.at(&["threads_per_run".into()])
        ));
    }
    if file.domains.is_empty() {
        problems.push(format!(
            "{}: no [[domain]] block: add at least one",
            locate.file()
        ));
    }
    for (b, block) in file.domains.iter().enumerate() {
        if block.psi.is_empty() {
            problems.push(format!(
                "{}: domain[{b}].psi is empty: list at least one Ψ",
                locate.at(&["domain".into(), b.into(), "psi".into()])
            ));
        }
    }
    for key in ["domain", "psi", "seed"] {
        if file.defaults.contains_key(key) {
            problems.push(format!(
                "{}: defaults.{key}: set {key} in the domain blocks{}",
                locate.at(&["defaults".into(), key.into()]),
                if key == "seed" { " (seeds = …)" } else { "" }
            ));
        }
    }
}

fn seed_list(seeds: &Seeds, locate: &Locator, problems: &mut Vec<String>) -> Vec<u64> {
    let list: Vec<u64> = match seeds {
        // Too many runs is reported by check_header; expand nothing then.
        Seeds::Count(n) if *n > guard::MAX_RUNS_PER_CAMPAIGN => return Vec::new(),
        Seeds::Count(n) => (1..=*n).collect(),
        Seeds::List(v) => v.clone(),
    };
    let unique: BTreeSet<_> = list.iter().collect();
    if list.is_empty() {
        problems.push(format!(
            "{}: seeds: give a count ≥ 1 or a non-empty list",
            locate.at(&["seeds".into()])
        ));
    } else if unique.len() != list.len() {
        problems.push(format!(
            "{}: seeds has repeated values: list each seed once",
            locate.at(&["seeds".into()])
        ));
    }
    // Expand each seed once so the repetition is reported only here.
    unique.into_iter().copied().collect()
}

/// N of Ψ number `k` of block `b`, as a TOML value (or none: the RunSpec
/// default `auto`).
fn block_count(
    block: &DomainBlock,
    k: usize,
    b: usize,
    locate: &Locator,
    problems: &mut Vec<String>,
) -> Option<toml::Value> {
    match &block.n {
        None => None,
        Some(BlockCount::One(v)) => Some(v.clone()),
        Some(BlockCount::PerPsi(list)) if list.len() == block.psi.len() => Some(list[k].clone()),
        Some(BlockCount::PerPsi(list)) => {
            if k == 0 {
                problems.push(format!(
                    "{}: domain[{b}].n has {} values for {} Ψ: give one N per Ψ, or a single N",
                    locate.at(&["domain".into(), b.into(), "n".into()]),
                    list.len(),
                    block.psi.len()
                ));
            }
            None
        }
    }
}

/// defaults ∪ block overrides ∪ the block's own keys.
fn merged_table(
    defaults: &toml::Table,
    block: &DomainBlock,
    psi: f64,
    seed: u64,
    n: Option<toml::Value>,
) -> toml::Value {
    let mut table = defaults.clone();
    table.extend(block.overrides.clone());
    table.insert("domain".into(), block.domain.clone());
    if let Some(shape) = &block.shape {
        table.insert("shape".into(), shape.clone());
    }
    table.insert("psi".into(), toml::Value::Float(psi));
    table.insert("seed".into(), toml::Value::Integer(seed as i64));
    if let Some(n) = n {
        table.insert("n".into(), n);
    }
    toml::Value::Table(table)
}

/// A step of a path into the TOML document.
pub enum PathStep {
    Key(String),
    Index(usize),
}

impl From<&str> for PathStep {
    fn from(s: &str) -> Self {
        PathStep::Key(s.to_string())
    }
}

impl From<usize> for PathStep {
    fn from(i: usize) -> Self {
        PathStep::Index(i)
    }
}

/// Finds the line of a key in the campaign text, for messages.
struct Locator<'a> {
    text: &'a str,
    path: PathBuf,
}

impl<'a> Locator<'a> {
    fn new(text: &'a str, path: &Path) -> Self {
        Locator {
            text,
            path: path.to_path_buf(),
        }
    }

    fn file(&self) -> String {
        self.path.display().to_string()
    }

    /// `file:line` of the value at `path` (or of the deepest part found).
    fn at(&self, path: &[PathStep]) -> String {
        let offset = DeTable::parse(self.text).ok().map(|root| {
            let mut span = root.span().start;
            let mut value: Option<&DeValue> = None;
            let mut table = Some(root.get_ref());
            for step in path {
                let next = match (step, table, value) {
                    (PathStep::Key(k), Some(t), _) => t
                        .iter()
                        .find(|(key, _)| key.get_ref().as_ref() == k.as_str())
                        .map(|(_, v)| v),
                    (PathStep::Index(i), _, Some(DeValue::Array(a))) => a.get(*i),
                    _ => None,
                };
                let Some(next) = next else { break };
                span = next.span().start;
                value = Some(next.get_ref());
                table = match next.get_ref() {
                    DeValue::Table(t) => Some(t),
                    _ => None,
                };
            }
            span
        });
        let line = offset.map(|o| self.text[..o.min(self.text.len())].matches('\n').count() + 1);
        match line {
            Some(l) => format!("{}:{l}", self.path.display()),
            None => self.file(),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn parse(text: &str) -> Result<Campaign, CampaignErrors> {
        parse_campaign(text, Path::new("c.toml"))
    }

    const GOOD: &str = "name = \"t\"\nseeds = [1, 2]\n[defaults]\nn = 10\n[[domain]]\ndomain = \"2d\"\npsi = [0.754, 0.585]\n[[domain]]\ndomain = \"3d\"\nshape = \"sphere\"\npsi = [1.0]\nn = [20]\n";

    #[test]
    fn expands_domain_by_psi_by_seed() {
        let c = parse(GOOD).unwrap();
        assert_eq!(c.runs.len(), 2 * 2 + 2);
        assert_eq!(c.max_attempts, 3);
        assert_eq!(c.threads_per_run, 2);
        let spheres: Vec<_> = c
            .runs
            .iter()
            .filter(|r| r.spec.shape() == granular_physics::geometry::ShapeKind::Sphere)
            .collect();
        assert_eq!(spheres.len(), 2);
        assert!(
            spheres
                .iter()
                .all(|r| r.spec.n == granular_physics::run::spec::ParticleCount::Count(20))
        );
        let keys: BTreeSet<_> = c.runs.iter().map(|r| &r.key).collect();
        assert_eq!(keys.len(), c.runs.len());
    }

    #[test]
    fn reports_every_problem_with_its_line() {
        let text = "name = \"bad name\"\nseeds = 1\nmax_attempts = 0\n[defaults]\ndt = 1.0\n[[domain]]\ndomain = \"2d\"\npsi = [1.3, 0.7]\n";
        let err = parse(text).unwrap_err();
        let all = err.0.join("\n");
        assert!(all.contains("c.toml:1: name"), "{all}");
        assert!(all.contains("c.toml:3: max_attempts = 0"), "{all}");
        assert!(
            all.contains("c.toml:8: domain[0].psi[0] = 1.3") && all.contains("choose Ψ in"),
            "{all}"
        );
        assert!(all.contains("exceeds t_col/20"), "{all}");
    }

    #[test]
    fn unknown_keys_and_bad_values_name_the_place() {
        let err = parse("name = \"t\"\nseeds = 1\n[defaults]\nspeed = 3\n[[domain]]\ndomain = \"2d\"\npsi = [0.7]\n").unwrap_err();
        assert!(err.0[0].contains("speed"), "{err}");
        let err = parse("name = \"t\"\nseeds = 1\n[[domain]]\ndomain = \"5d\"\npsi = [0.7]\n")
            .unwrap_err();
        assert!(
            err.0[0].contains("c.toml:3") && err.0[0].contains("5d"),
            "{err}"
        );
        let err =
            parse("name = \"t\"\nseeds = 1\nbogus = 2\n[[domain]]\ndomain = \"2d\"\npsi = [0.7]\n")
                .unwrap_err();
        assert!(
            err.0[0].contains("line 3") && err.0[0].contains("bogus"),
            "{err}"
        );
        let err = parse(
            "name = \"t\"\nseeds = [1, 1]\n[[domain]]\ndomain = \"2d\"\npsi = [0.7]\nn = [1, 2]\n",
        )
        .unwrap_err();
        assert_eq!(err.0.len(), 2, "{err}");
    }

    #[test]
    fn shipped_campaigns_are_valid() {
        for name in ["smoke", "demo", "paper"] {
            let path =
                Path::new(env!("CARGO_MANIFEST_DIR")).join(format!("../../campaigns/{name}.toml"));
            if name != "smoke" && !path.exists() {
                continue;
            }
            let c = load_campaign(&path).unwrap_or_else(|e| panic!("{name}: {e}"));
            assert_eq!(c.name, name);
        }
    }
}
