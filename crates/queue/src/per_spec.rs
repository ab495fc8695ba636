//! Work that depends on a run's spec but not on its seed, done once per
//! distinct spec: the seeds of one Ψ share their particle template, time
//! step, size checks and cost model, whose geometry (the union volume of
//! the clusters) takes about a millisecond per run. A 10,000-run campaign
//! (20 Ψ × 500 seeds) computed it 10,000 times in `plan`, `submit`'s
//! expansion and its resolved specs; now 20 times.
//!
//! Sharing is exact, not approximate: the functions shared this way
//! ([`RunSpec::resolved`], [`RunSpec::problems`],
//! [`crate::guard::run_size_problems`], [`granular_physics::run::plan::plan`])
//! never read the seed, and the key is the spec's whole JSON with the seed
//! set to 0, so two specs share only when they differ in nothing but the
//! seed (a test compares every shared answer with the one computed alone).

use std::collections::HashMap;

use granular_physics::run::spec::RunSpec;

/// Answers computed once per spec-without-its-seed.
pub struct PerSpec<T> {
    known: HashMap<Vec<u8>, T>,
}

impl<T: Clone> PerSpec<T> {
    pub fn new() -> Self {
        PerSpec {
            known: HashMap::new(),
        }
    }

    /// `compute(spec)`, or the answer already computed for a spec that
    /// differs from `spec` only in its seed. `compute` must not read the
    /// seed.
    pub fn get(&mut self, spec: &RunSpec, compute: impl FnOnce(&RunSpec) -> T) -> T {
        let key = seedless_key(spec);
        if let Some(known) = self.known.get(&key) {
            return known.clone();
        }
        let answer = compute(spec);
        self.known.insert(key, answer.clone());
        answer
    }
}

impl<T: Clone> Default for PerSpec<T> {
    fn default() -> Self {
        Self::new()
    }
}

/// The resolved spec ([`RunSpec::resolved`]) of each run, resolving each
/// distinct spec-without-its-seed once.
pub struct Resolved(PerSpec<RunSpec>);

impl Resolved {
    pub fn new() -> Self {
        Resolved(PerSpec::new())
    }

    /// `spec.resolved()`.
    pub fn of(&mut self, spec: &RunSpec) -> RunSpec {
        let shared = self.0.get(spec, RunSpec::resolved);
        RunSpec {
            seed: spec.seed,
            ..shared
        }
    }
}

impl Default for Resolved {
    fn default() -> Self {
        Self::new()
    }
}

/// The spec's JSON with the seed set to 0 (lossless: floats in shortest
/// round-trip form, so -0.0 and 0.0 differ).
fn seedless_key(spec: &RunSpec) -> Vec<u8> {
    let seedless = RunSpec {
        seed: 0,
        ..spec.clone()
    };
    // Serialising plain data to JSON cannot fail.
    serde_json::to_vec(&seedless).expect("RunSpec serialises")
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::spec::{parse_campaign, run_key};

    /// Every shared answer is the one computed for the run alone: over a
    /// campaign of two domains, several Ψ, N per Ψ and overrides.
    #[test]
    fn shared_answers_equal_those_computed_alone() {
        let text = r#"
name = "share"
seeds = 3
[defaults]
n = 12
[[domain]]
domain = "2d"
psi = [0.96, 0.754, 0.6]
n = [10, 12, 14]
[[domain]]
domain = "3d"
psi = [0.86, 0.702]
[domain.overrides]
polydispersity = 0.1
"#;
        let c = parse_campaign(text, std::path::Path::new("share.toml")).unwrap();
        assert_eq!(c.runs.len(), 15);
        let mut resolved = Resolved::new();
        let mut plans = PerSpec::new();
        let mut problems = PerSpec::new();
        let mut computed = 0;
        for r in &c.runs {
            assert_eq!(r.key, run_key(&r.spec), "{r:?}");
            assert_eq!(resolved.of(&r.spec), r.spec.resolved());
            // What submit stores as the run's spec_json.
            let once = resolved.of(&r.spec);
            let twice = resolved.of(&once);
            assert_eq!(
                serde_json::to_vec(&twice).unwrap(),
                r.spec.resolved().canonical_json()
            );
            let plan = plans.get(&r.spec, |s| {
                computed += 1;
                granular_physics::run::plan::plan(s, 1).unwrap()
            });
            assert_eq!(plan, granular_physics::run::plan::plan(&r.spec, 1).unwrap());
            let p = problems.get(&r.spec, |s| {
                (s.problems(), crate::guard::run_size_problems(s, false))
            });
            assert_eq!(p.0, r.spec.problems());
            assert_eq!(p.1, crate::guard::run_size_problems(&r.spec, false));
        }
        assert_eq!(computed, 5, "one plan per Ψ");
    }

    /// Specs that differ in anything but the seed do not share, not even
    /// Ψ = 0.0 and −0.0 (equal as numbers, not as specs).
    #[test]
    fn only_the_seed_is_ignored() {
        let a: RunSpec = toml::from_str("domain = \"2d\"\npsi = 0.8\nseed = 1\nn = 10\n").unwrap();
        let mut shared: PerSpec<u64> = PerSpec::new();
        assert_eq!(shared.get(&a, |s| s.seed), 1);
        assert_eq!(
            shared.get(
                &RunSpec {
                    seed: 7,
                    ..a.clone()
                },
                |_| 99
            ),
            1
        );
        let other_n = RunSpec {
            n: granular_physics::run::spec::ParticleCount::Count(11),
            ..a.clone()
        };
        assert_eq!(shared.get(&other_n, |_| 2), 2);
        let zero = RunSpec {
            psi: 0.0,
            ..a.clone()
        };
        let negative_zero = RunSpec {
            psi: -0.0,
            ..a.clone()
        };
        assert_eq!(shared.get(&zero, |_| 3), 3);
        assert_eq!(shared.get(&negative_zero, |_| 4), 4);
    }
}
