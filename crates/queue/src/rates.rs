//! Which particle-step rates turn a plan's particle-steps into hours on
//! this machine, in this order: the finished runs of the campaign database
//! on this host (per shape and threads per run), a calibration of this host
//! stored by `campaign calibrate` ([`super::calibration`]), and only then
//! the rates built into the plan ([`granular_physics::run::plan::rate`], measured once
//! on this project's 2-core VM).
//!
//! A rate here is in particle-steps of the dense phases per second: a
//! finished run's fill particle-steps count `1 / fill_rate_factor` each,
//! as the plan counts them ([`granular_physics::run::plan::RunPlan::work`]), so that
//! the plan's hours are its work over the rate whatever the source.

use serde::Serialize;

use super::calibration::Calibration;
use granular_physics::geometry::ShapeKind;
use granular_physics::run::plan::{fill_rate_factor, plan, rate as built_in_rate};
use granular_physics::run::result::RunResult;
use granular_physics::run::spec::{Domain, Fill};

/// One finished run as a rate sample.
#[derive(Debug, Clone, PartialEq)]
pub struct FinishedSample {
    pub shape: ShapeKind,
    /// Threads the run ran on.
    pub threads: usize,
    /// Its particle-steps, the fill's counted `1 / fill_rate_factor` each [-].
    pub work: f64,
    /// Its wall time over all attempts [s].
    pub wall_s: f64,
    /// When it ended (Unix ms).
    pub ended_ms: i64,
    pub domain: Domain,
    pub fill: Fill,
    /// Its settling, compression and measurement steps over those the
    /// plan of its spec predicts (`None` where the plan predicts none, or
    /// the spec does not plan) [-].
    pub phase_ratios: [Option<f64>; 3],
}

impl FinishedSample {
    /// The sample of a done run's result (`None` for a result without
    /// wall time or particle-steps), ended at `ended_ms`. After the fill
    /// every particle moves each step, so the fill's particle-steps are the
    /// total less N per step of the later phases.
    pub fn of(result: &RunResult, ended_ms: i64) -> Option<Self> {
        let wall_s = result.wall_time_s;
        if !(wall_s.is_finite() && wall_s > 0.0) || result.particle_steps == 0 {
            return None;
        }
        let total = result.particle_steps as f64;
        let after_fill =
            result.steps.saturating_sub(result.phase_steps.fill) as f64 * result.n_particles as f64;
        let fill = (total - after_fill).max(0.0);
        let ratio =
            |actual: u64, planned: u64| (planned > 0).then(|| actual as f64 / planned as f64);
        let steps = &result.phase_steps;
        let phase_ratios = plan(&result.spec, result.threads.max(1)).map_or([None; 3], |p| {
            [
                ratio(steps.settle, p.settle_steps),
                ratio(steps.compress, p.compress_steps),
                ratio(steps.measure, p.measure_steps),
            ]
        });
        Some(FinishedSample {
            shape: result.shape,
            threads: result.threads.max(1),
            work: total - fill + fill / fill_rate_factor(result.shape, result.fill),
            wall_s,
            ended_ms,
            domain: result.spec.domain,
            fill: result.fill,
            phase_ratios,
        })
    }
}

/// Where a rate comes from.
#[derive(Debug, Clone, PartialEq, Serialize)]
#[serde(tag = "source", rename_all = "kebab-case")]
pub enum RateSource {
    /// The finished runs of this database on this host.
    FinishedRuns {
        host: String,
        runs: usize,
        /// When the latest of them ended (UTC).
        latest: String,
    },
    /// `campaign calibrate` on this host.
    Calibration {
        host: String,
        /// When it was measured (UTC).
        measured: String,
        code_version: String,
        /// Where it is stored.
        file: String,
    },
    /// Built into the plan: this project's 2-core VM, 2026-12-16/17.
    BuiltIn,
}

/// A rate as used, with its source.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct RateUsed {
    pub shape: ShapeKind,
    pub threads: usize,
    /// Particle-steps of the dense phases per second [1/s].
    pub particle_steps_per_s: f64,
    #[serde(flatten)]
    pub source: RateSource,
}

/// The rates a plan or an ETA may use, in their order.
#[derive(Debug, Clone, Default)]
pub struct Rates {
    /// This host's name.
    pub host: String,
    /// Finished runs of the database on this host.
    pub finished: Vec<FinishedSample>,
    /// This host's calibration, if one is stored, and its file.
    pub calibration: Option<(Calibration, String)>,
}

/// Finished runs of the same domain, shape and fill a phase needs before
/// their steps correct a running run's plan ([`Rates::phase_correction`]).
pub const MIN_CORRECTION_RUNS: usize = 3;

impl Rates {
    /// The per-database correction of a running run's plan: for its
    /// settling, compression and measurement, the median of actual over
    /// planned steps among the finished runs here of the same domain,
    /// shape and fill, where at least [`MIN_CORRECTION_RUNS`] have one;
    /// else 1 [-]. Offline on the equivalence archives it moved the
    /// ETA's median error by 0–6 points (docs/operations.md).
    pub fn phase_correction(&self, domain: Domain, shape: ShapeKind, fill: Fill) -> [f64; 3] {
        let mut out = [1.0; 3];
        for (i, factor) in out.iter_mut().enumerate() {
            let mut v: Vec<f64> = self
                .finished
                .iter()
                .filter(|s| s.domain == domain && s.shape == shape && s.fill == fill)
                .filter_map(|s| s.phase_ratios[i])
                .filter(|r| r.is_finite())
                .collect();
            if v.len() >= MIN_CORRECTION_RUNS {
                v.sort_by(f64::total_cmp);
                let m = v.len() / 2;
                *factor = if v.len() % 2 == 1 {
                    v[m]
                } else {
                    0.5 * (v[m - 1] + v[m])
                };
            }
        }
        out
    }

    /// Only the built-in rates.
    pub fn built_in() -> Self {
        Rates::default()
    }

    /// The rate of one run of `shape` on `threads` threads, from the first
    /// source that has one: finished runs of that shape and thread count
    /// (their work over their wall time, summed), the calibration (more
    /// than two threads count as its two), the built-in rates.
    pub fn rate(&self, shape: ShapeKind, threads: usize) -> RateUsed {
        let threads = threads.max(1);
        let same: Vec<&FinishedSample> = self
            .finished
            .iter()
            .filter(|s| s.shape == shape && s.threads == threads)
            .collect();
        let wall: f64 = same.iter().map(|s| s.wall_s).sum();
        if !same.is_empty() && wall > 0.0 {
            let work: f64 = same.iter().map(|s| s.work).sum();
            let latest = same.iter().map(|s| s.ended_ms).max().unwrap_or(0);
            return RateUsed {
                shape,
                threads,
                particle_steps_per_s: work / wall,
                source: RateSource::FinishedRuns {
                    host: self.host.clone(),
                    runs: same.len(),
                    latest: super::display::utc(latest),
                },
            };
        }
        if let Some((c, file)) = &self.calibration
            && let Some(r) = c.rate(shape, threads)
        {
            return RateUsed {
                shape,
                threads,
                particle_steps_per_s: r,
                source: RateSource::Calibration {
                    host: c.host.clone(),
                    measured: c.measured.clone(),
                    code_version: c.code_version.clone(),
                    file: file.clone(),
                },
            };
        }
        RateUsed {
            shape,
            threads,
            particle_steps_per_s: built_in_rate(shape, threads),
            source: RateSource::BuiltIn,
        }
    }
}

/// The rates of `used` in words, one clause per rate: `crosses on 2
/// threads 1.9 M/s (3 finished runs on HOST, the latest 2026-…)`.
pub fn describe(used: &[RateUsed]) -> String {
    let clauses: Vec<String> = used
        .iter()
        .map(|u| {
            let what = format!(
                "{} on {} thread{} {:.2} M/s",
                match u.shape {
                    ShapeKind::Sphere => "spheres",
                    ShapeKind::Cross => "crosses",
                    ShapeKind::Star => "stars",
                },
                u.threads,
                if u.threads == 1 { "" } else { "s" },
                u.particle_steps_per_s / 1e6
            );
            let whence = match &u.source {
                RateSource::FinishedRuns { host, runs, latest } => format!(
                    "{runs} finished run{} of this database on {host}, the latest ended {latest}",
                    if *runs == 1 { "" } else { "s" }
                ),
                RateSource::Calibration {
                    host,
                    measured,
                    code_version,
                    file,
                } => format!(
                    "campaign calibrate on {host}, measured {measured} with {code_version} ({file})"
                ),
                RateSource::BuiltIn => "built in: this project's 2-core VM, measured 2026-12-16/17; run `campaign calibrate` for this machine's".into(),
            };
            format!("{what} ({whence})")
        })
        .collect();
    clauses.join("; ")
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::calibration::{CalibratedRate, Calibration};

    fn sample(shape: ShapeKind, threads: usize, work: f64, wall_s: f64) -> FinishedSample {
        FinishedSample {
            shape,
            threads,
            work,
            wall_s,
            ended_ms: 0,
            domain: Domain::ThreeD,
            fill: Fill::Drop,
            phase_ratios: [None; 3],
        }
    }

    /// A phase's correction is the median of actual over planned steps of
    /// the finished runs of the same domain, shape and fill, once at least
    /// three have it.
    #[test]
    fn the_phase_correction_is_the_median_of_like_runs() {
        let with = |ratios: [Option<f64>; 3], shape| FinishedSample {
            phase_ratios: ratios,
            ..sample(shape, 1, 1.0, 1.0)
        };
        let mut rates = Rates::built_in();
        rates.finished = vec![
            with([Some(0.5), Some(2.0), None], ShapeKind::Star),
            with([Some(0.7), Some(1.0), Some(0.1)], ShapeKind::Star),
            with([Some(0.6), None, Some(0.3)], ShapeKind::Star),
            with([Some(0.9), Some(3.0), Some(0.2)], ShapeKind::Star),
            // Another shape, another fill: not counted.
            with([Some(9.0), Some(9.0), Some(9.0)], ShapeKind::Cross),
        ];
        rates.finished.push(FinishedSample {
            fill: Fill::Pour,
            ..with([Some(9.0), Some(9.0), Some(9.0)], ShapeKind::Star)
        });
        let c = rates.phase_correction(Domain::ThreeD, ShapeKind::Star, Fill::Drop);
        // Settle: 0.5, 0.6, 0.7, 0.9; compress: 1, 2, 3; measure: 0.1, 0.2, 0.3.
        assert!((c[0] - 0.65).abs() < 1e-12, "{c:?}");
        assert_eq!([c[1], c[2]], [2.0, 0.2]);
        // Two like runs only: no correction.
        rates.finished.truncate(2);
        let c = rates.phase_correction(Domain::ThreeD, ShapeKind::Star, Fill::Drop);
        assert_eq!(c, [1.0; 3]);
        assert_eq!(
            rates.phase_correction(Domain::TwoD, ShapeKind::Star, Fill::Drop),
            [1.0; 3]
        );
    }

    fn calibration() -> Calibration {
        let rate = |shape, threads, r| CalibratedRate {
            shape,
            threads,
            runs_at_once: 1,
            particles: 300,
            settled: true,
            steps: 1000,
            seconds: 1.0,
            particle_steps_per_s: r,
        };
        Calibration {
            host: "here".into(),
            measured: "2026-12-20 10:00:00 UTC".into(),
            measured_ms: 0,
            code_version: "test".into(),
            rates: vec![
                rate(ShapeKind::Cross, 1, 1.0e6),
                rate(ShapeKind::Cross, 2, 1.5e6),
                rate(ShapeKind::Star, 2, 0.7e6),
            ],
        }
    }

    /// Finished runs first (per shape and threads), then the calibration,
    /// then the built-in rates.
    #[test]
    fn finished_runs_then_calibration_then_built_in() {
        let mut rates = Rates::built_in();
        let built = rates.rate(ShapeKind::Cross, 2);
        assert_eq!(built.source, RateSource::BuiltIn);
        assert_eq!(
            built.particle_steps_per_s,
            built_in_rate(ShapeKind::Cross, 2)
        );
        rates.host = "here".into();
        rates.calibration = Some((calibration(), "c.json".into()));
        let cal = rates.rate(ShapeKind::Cross, 2);
        assert!(matches!(cal.source, RateSource::Calibration { .. }));
        assert_eq!(cal.particle_steps_per_s, 1.5e6);
        // More than two threads: the calibration's two.
        assert_eq!(rates.rate(ShapeKind::Cross, 4).particle_steps_per_s, 1.5e6);
        // No calibrated spheres: built in.
        assert_eq!(rates.rate(ShapeKind::Sphere, 2).source, RateSource::BuiltIn);
        // Stars on one thread were not calibrated: built in.
        assert_eq!(rates.rate(ShapeKind::Star, 1).source, RateSource::BuiltIn);
        // Finished runs of crosses on 2 threads: their summed work over
        // their summed wall time; other shapes and threads unaffected.
        rates.finished = vec![
            sample(ShapeKind::Cross, 2, 3.0e8, 100.0),
            sample(ShapeKind::Cross, 2, 1.0e8, 100.0),
            sample(ShapeKind::Cross, 1, 9.0e8, 100.0),
        ];
        let fin = rates.rate(ShapeKind::Cross, 2);
        assert_eq!(fin.particle_steps_per_s, 2.0e6);
        assert!(matches!(
            fin.source,
            RateSource::FinishedRuns { runs: 2, .. }
        ));
        assert_eq!(rates.rate(ShapeKind::Cross, 1).particle_steps_per_s, 9.0e6);
        assert_eq!(rates.rate(ShapeKind::Star, 2).particle_steps_per_s, 0.7e6);
        let words = describe(&[fin, rates.rate(ShapeKind::Star, 2)]);
        assert!(
            words.contains("2 finished runs of this database on here"),
            "{words}"
        );
        assert!(words.contains("campaign calibrate on here"), "{words}");
    }

    /// A finished run's fill particle-steps (the total less N per later
    /// step) count `1 / fill_rate_factor` each.
    #[test]
    fn a_finished_run_counts_its_fill_as_the_plan_does() {
        let text = include_str!("../../physics/tests/snapshots/result-drop-3d-star.json");
        let result = RunResult::from_json(text).unwrap();
        let s = FinishedSample::of(&result, 7).unwrap();
        let total = result.particle_steps as f64;
        let later = (result.steps - result.phase_steps.fill) as f64 * result.n_particles as f64;
        let fill = total - later;
        assert!(fill >= 0.0);
        let expected = later + fill / fill_rate_factor(result.shape, result.fill);
        assert!((s.work - expected).abs() <= 1e-9 * expected);
        assert_eq!(s.wall_s, result.wall_time_s);
        assert_eq!(s.threads, result.threads.max(1));
        // Its phases against the plan of its own spec.
        let p = plan(&result.spec, s.threads).unwrap();
        let settle = result.phase_steps.settle as f64 / p.settle_steps as f64;
        assert_eq!(s.phase_ratios[0], Some(settle));
        assert_eq!((s.domain, s.fill), (result.spec.domain, result.fill));
        let mut no_wall = result.clone();
        no_wall.wall_time_s = 0.0;
        assert_eq!(FinishedSample::of(&no_wall, 7), None);
    }
}
