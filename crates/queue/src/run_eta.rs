//! A running run's ETA: the work the plan's phase model leaves after where
//! the run is (the rest of the fill, settle, compress and measure, with
//! the steps the plan predicts for each), divided by the run's own
//! measured rate: in the fill its average so far, after the fill that of
//! its dense phases (which go slower per particle-step than the fill's
//! average suggests). Never the current phase's fraction extrapolated:
//! a phase that ends by a rule (rest, the target force, equilibrium) has no
//! known length, and its fraction says nothing about the phases after it.
//!
//! Work is counted in particle-steps of the dense phases
//! ([`RunPlan::work`]): the fill's particle-steps count `1 /
//! fill_rate_factor` each, both in what is left and in what is done, so
//! that the run's own rate carries over from the fill to the dense phases.
//! What the run has shown corrects the model where that is honest: once
//! [`MIN_FILL_SHARE`] of the fill's predicted work is done, the rest of
//! the fill is scaled by the measured over the predicted particle-steps so
//! far; after the fill, its real count and the real N replace the plan's.

use serde::Serialize;

use super::rates::Rates;
use granular_physics::run::plan::{RunPlan, plan};
use granular_physics::run::progress::RunProgress;
use granular_physics::run::protocol::Phase;
use granular_physics::run::spec::RunSpec;

/// Wall time a run must have run before its own rate counts [s]; before,
/// the plan's rate ([`Rates`]) stands in.
pub const MIN_MEASURED_S: f64 = 10.0;

/// How many seconds of the run's average rate so far stand beside the
/// dense phases' own rate in a dense phase's ETA [s]: the dense rate
/// takes over once it has spanned several times this.
pub const DENSE_PRIOR_S: f64 = 10.0;

/// Share of the fill's predicted particle-steps the model must see done
/// before the measured ones scale the rest of the fill [-].
pub const MIN_FILL_SHARE: f64 = 0.05;

/// What is left of a run, and how fast it goes.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct RunRemainder {
    /// Work left, in particle-steps of the dense phases [-].
    pub work_left: f64,
    /// Work done so far, in the same units; `None` where the run's
    /// progress does not count its particle-steps (an older run).
    pub work_done: Option<f64>,
    /// The rate the ETA divides by [particle-steps of the dense phases/s]:
    /// after the fill the dense phases' own, else the run's average.
    pub rate: f64,
    /// Whether `rate` is the run's own (else the plan's rate).
    pub own_rate: bool,
    /// Particle-steps per second so far, as counted (for display) [1/s].
    pub particle_steps_per_s: Option<f64>,
    /// Wall time left [s].
    pub eta_s: f64,
}

/// What is left of a run planned as `plan` that is at `progress` (`None`:
/// not started), with `plan_rate` [particle-steps of the dense phases/s]
/// standing in for its own rate until it has one.
pub fn remainder(plan: &RunPlan, progress: Option<&RunProgress>, plan_rate: f64) -> RunRemainder {
    let Some(p) = progress else {
        return RunRemainder {
            work_left: plan.work(),
            work_done: None,
            rate: plan_rate,
            own_rate: false,
            particle_steps_per_s: None,
            eta_s: plan.work() / plan_rate,
        };
    };
    let factor = plan.fill_rate_factor;
    let planned_steps = |phase: Phase| -> f64 {
        (match phase {
            Phase::Fill => plan.fill_steps,
            Phase::Settle => plan.settle_steps,
            Phase::Compress => plan.compress_steps,
            Phase::Equilibrate | Phase::Hold => plan.measure_steps,
            Phase::Done => 0,
        }) as f64
    };
    // Steps into the current phase; without its start (an older run's
    // progress), the fraction of its planned steps.
    let into = match p.phase_start_step {
        Some(start) => p.step.saturating_sub(start) as f64,
        None => p.fraction.clamp(0.0, 1.0) * planned_steps(p.phase),
    };
    // What is left of the current phase: its planned steps less those
    // done. A phase that ends by a rule under a cap (settling, the
    // equilibrium measurement) and has run past half its planned steps
    // is expected to last as long again as it has so far, up to its cap:
    // the plan's guess of when the rule fires has been shown short.
    let rest_of = |phase: Phase| {
        let planned = (planned_steps(phase) - into).max(0.0);
        match p.phase_cap_step {
            Some(cap) if matches!(phase, Phase::Settle | Phase::Equilibrate) => {
                planned.max(into.min(cap.saturating_sub(p.step) as f64))
            }
            _ => planned,
        }
    };
    let n_now = p.n_particles.map_or(plan.n as f64, |n| n as f64);
    let done = p.particle_steps.map(|d| d as f64);
    let (fill_left, dense_left) = match p.phase {
        Phase::Fill => {
            let into_fill = p
                .phase_start_step
                .map(|start| p.step.saturating_sub(start) as f64);
            let share = plan.fill_share_done(plan.fill_periods_done(p.fraction, into_fill));
            let predicted = plan.fill_particle_steps;
            let scale = match done {
                Some(d) if share >= MIN_FILL_SHARE && predicted > 0.0 => d / (predicted * share),
                _ => 1.0,
            };
            let dense = (plan.settle_steps + plan.compress_steps + plan.measure_steps) as f64;
            (predicted * (1.0 - share) * scale, plan.n as f64 * dense)
        }
        Phase::Settle => (
            0.0,
            n_now * (rest_of(Phase::Settle) + (plan.compress_steps + plan.measure_steps) as f64),
        ),
        Phase::Compress => (
            0.0,
            n_now * (rest_of(Phase::Compress) + plan.measure_steps as f64),
        ),
        Phase::Equilibrate | Phase::Hold => (0.0, n_now * rest_of(p.phase)),
        Phase::Done => (0.0, 0.0),
    };
    let work_left = fill_left / factor + dense_left;
    let work_done = done.map(|d| match p.phase {
        Phase::Fill => d / factor,
        _ => {
            let fill = p.fill_particle_steps.map_or(0.0, |f| (f as f64).min(d));
            fill / factor + (d - fill)
        }
    });
    let wall = p.wall_time_s.filter(|w| w.is_finite() && *w > 0.0);
    let own = match (work_done, wall) {
        (Some(w), Some(t)) if t >= MIN_MEASURED_S && w > 0.0 => Some(w / t),
        _ => None,
    };
    // After the fill the work left is dense, and the dense phases go at
    // their own pace, not at the fill's: their rate so far in this
    // attempt, leaning on the run's average until it has spanned a few
    // seconds (each weighs as if it had run DENSE_PRIOR_S).
    let dense = match p.phase {
        Phase::Fill | Phase::Done => None,
        _ => p.dense_rate().and_then(|(r, span)| match own {
            Some(prior) => Some((r * span + prior * DENSE_PRIOR_S) / (span + DENSE_PRIOR_S)),
            None => (span >= MIN_MEASURED_S).then_some(r),
        }),
    };
    let rate = dense.or(own).unwrap_or(plan_rate);
    RunRemainder {
        work_left,
        work_done,
        rate,
        own_rate: own.is_some() || dense.is_some(),
        particle_steps_per_s: done.zip(wall).map(|(d, t)| d / t),
        eta_s: work_left / rate,
    }
}

/// Scale the plan's settling, compression and measurement steps by
/// `factors` (in that order), and its particle-steps with them.
pub fn correct_phases(plan: &mut RunPlan, factors: [f64; 3]) {
    let scale = |steps: u64, f: f64| (steps as f64 * f).round() as u64;
    plan.settle_steps = scale(plan.settle_steps, factors[0]);
    plan.compress_steps = scale(plan.compress_steps, factors[1]);
    plan.measure_steps = scale(plan.measure_steps, factors[2]);
    let dense = (plan.settle_steps + plan.compress_steps + plan.measure_steps) as f64;
    plan.particle_steps = plan.fill_particle_steps + plan.n as f64 * dense;
}

/// The plan of a running run of `spec` on `threads` threads, its dense
/// phases corrected by this database's finished runs of the same kind
/// ([`Rates::phase_correction`]); `None` where the spec does not plan.
pub fn corrected_plan(spec: &RunSpec, threads: usize, rates: &Rates) -> Option<RunPlan> {
    let mut p = plan(spec, threads).ok()?;
    correct_phases(
        &mut p,
        rates.phase_correction(spec.domain, spec.shape(), spec.fill),
    );
    Some(p)
}

/// The remainder of a run of `spec` on `threads` threads at `progress`,
/// with the plan's rate from `rates` and its phases corrected by them
/// ([`corrected_plan`]); `None` where the spec does not plan (then there
/// is no model to ask).
pub fn run_remainder(
    spec: &RunSpec,
    threads: usize,
    progress: Option<&RunProgress>,
    rates: &Rates,
) -> Option<RunRemainder> {
    let threads = progress.and_then(|p| p.threads).unwrap_or(threads);
    let p = corrected_plan(spec, threads, rates)?;
    let rate = rates.rate(spec.shape(), threads).particle_steps_per_s;
    Some(remainder(&p, progress, rate))
}

#[cfg(test)]
mod tests {
    use super::*;
    use granular_physics::run::plan::plan;
    use granular_physics::run::spec::{Domain, Fill, ParticleCount};

    fn drop_plan() -> RunPlan {
        let mut spec = RunSpec::paper(Domain::ThreeD, 0.53, 1);
        spec.fill = Fill::Drop;
        spec.n = ParticleCount::Count(700);
        spec.width_over_length = Some(6.0);
        plan(&spec, 2).unwrap()
    }

    fn at(phase: Phase, fraction: f64, step: u64, start: u64) -> RunProgress {
        RunProgress {
            phase,
            fraction,
            sim_time_s: 0.0,
            step,
            n_particles: Some(700),
            particle_steps: None,
            fill_particle_steps: None,
            wall_time_s: None,
            phase_start_step: Some(start),
            threads: Some(2),
            phase_cap_step: None,
            phase_mark: None,
            dense_mark: None,
        }
    }

    /// 1,000 steps into the compression, 100 s into the run: 1.2e8
    /// particle-steps, 4e7 of them the fill's.
    fn compressing_after_100_s() -> RunProgress {
        let mut q = at(Phase::Compress, 0.17, 200_000, 199_000);
        q.particle_steps = Some(120_000_000);
        q.fill_particle_steps = Some(40_000_000);
        q.wall_time_s = Some(100.0);
        q
    }

    /// Not started: the plan's work at the plan's rate.
    #[test]
    fn before_it_starts_the_plan_and_its_rate() {
        let p = drop_plan();
        let r = remainder(&p, None, 2e6);
        assert_eq!(r.work_left, p.work());
        assert_eq!(r.eta_s, p.work() / 2e6);
        assert!(!r.own_rate);
    }

    /// In a dense phase: the planned steps left of it and of the phases
    /// after it, N each, over the run's own rate; the phase's fraction
    /// plays no part.
    #[test]
    fn a_dense_phase_leaves_the_planned_steps_at_the_runs_own_rate() {
        let p = drop_plan();
        let mut q = compressing_after_100_s();
        let r = remainder(&p, Some(&q), 5e6);
        let left = 700.0 * ((p.compress_steps as f64 - 1000.0).max(0.0) + p.measure_steps as f64);
        assert!((r.work_left - left).abs() <= 1e-9 * left, "{r:?}");
        let done = 4e7 / p.fill_rate_factor + 8e7;
        assert!(r.own_rate);
        assert!((r.rate - done / 100.0).abs() <= 1e-9 * r.rate);
        assert!((r.eta_s - left / (done / 100.0)).abs() <= 1e-9 * r.eta_s);
        assert_eq!(r.particle_steps_per_s, Some(1.2e6));
        q.fraction = 0.9;
        assert_eq!(remainder(&p, Some(&q), 5e6).eta_s, r.eta_s);
        // An equilibration past its planned time has nothing left: not the
        // cap's length extrapolated from its fraction.
        let mut e = q;
        e.phase = Phase::Equilibrate;
        e.fraction = 0.02;
        e.phase_start_step = Some(200_000 - p.measure_steps - 10);
        assert_eq!(remainder(&p, Some(&e), 5e6).work_left, 0.0);
        // Not yet MIN_MEASURED_S of wall time: the plan's rate.
        q.wall_time_s = Some(0.5 * MIN_MEASURED_S);
        let early = remainder(&p, Some(&q), 5e6);
        assert!(!early.own_rate);
        assert_eq!(early.rate, 5e6);
    }

    /// After the fill the dense phases' own rate in this attempt divides
    /// the work left, leaning on the run's average by DENSE_PRIOR_S
    /// seconds' weight; in the fill, and without a dense mark, the average.
    #[test]
    fn after_the_fill_the_dense_phases_own_rate_takes_over() {
        use granular_physics::run::progress::RateMark;
        let p = drop_plan();
        let mut q = compressing_after_100_s();
        let average = remainder(&p, Some(&q), 5e6).rate;
        // 6e7 particle-steps in the last 40 s: 1.5e6/s.
        q.dense_mark = Some(RateMark {
            wall_time_s: 60.0,
            particle_steps: 60_000_000,
        });
        let r = remainder(&p, Some(&q), 5e6);
        let expected = (1.5e6 * 40.0 + average * DENSE_PRIOR_S) / (40.0 + DENSE_PRIOR_S);
        assert!((r.rate - expected).abs() <= 1e-9 * expected, "{r:?}");
        assert!((r.eta_s - r.work_left / expected).abs() <= 1e-9 * r.eta_s);
        // The longer the dense phases ran, the less the average counts.
        q.dense_mark = Some(RateMark {
            wall_time_s: 0.0,
            particle_steps: 0,
        });
        q.wall_time_s = Some(1000.0);
        q.particle_steps = Some(1_500_000_000);
        let long = remainder(&p, Some(&q), 5e6);
        assert!((long.rate - 1.5e6).abs() < 0.02 * 1.5e6, "{long:?}");
        // No time spanned yet: the average.
        q.dense_mark = Some(RateMark {
            wall_time_s: 1000.0,
            particle_steps: 1_500_000_000,
        });
        let just = remainder(&p, Some(&q), 5e6);
        q.dense_mark = None;
        assert_eq!(just.rate, remainder(&p, Some(&q), 5e6).rate);
        // In the fill the mark plays no part.
        let mut f = at(Phase::Fill, 0.5, 1000, 0);
        f.particle_steps = Some(1_000_000);
        f.wall_time_s = Some(20.0);
        let without = remainder(&p, Some(&f), 5e6);
        f.dense_mark = Some(RateMark {
            wall_time_s: 10.0,
            particle_steps: 0,
        });
        assert_eq!(remainder(&p, Some(&f), 5e6), without);
    }

    /// A capped phase that has run past half its planned steps is
    /// expected to last as long again, up to its cap; before that, and
    /// without a cap, the plan's steps.
    #[test]
    fn a_phase_that_outlasts_its_plan_lasts_as_long_again_up_to_its_cap() {
        let p = drop_plan();
        let planned = p.settle_steps;
        let after = (p.compress_steps + p.measure_steps) as f64;
        let start = 100_000;
        let work_at = |into: u64, cap: Option<u64>| {
            let mut q = at(Phase::Settle, 0.1, start + into, start);
            q.phase_cap_step = cap;
            remainder(&p, Some(&q), 5e6).work_left / 700.0 - after
        };
        let far = Some(start + 100 * planned);
        // Early in the phase: the plan.
        assert_eq!(work_at(planned / 4, far), (planned - planned / 4) as f64);
        // Past its plan: as long again as so far.
        assert_eq!(work_at(3 * planned, far), (3 * planned) as f64);
        // … but not past the cap.
        let near = Some(start + 4 * planned);
        assert_eq!(work_at(3 * planned, near), planned as f64);
        // Without a cap: nothing left once the plan's steps are done.
        assert_eq!(work_at(3 * planned, None), 0.0);
    }

    /// In the fill: once enough of it is done, the rest of the fill is the
    /// model's, scaled by the measured over the predicted particle-steps so
    /// far (a fill the model overestimates twofold is left at half).
    #[test]
    fn the_fill_is_scaled_by_what_it_has_shown() {
        let p = drop_plan();
        let half = p.fill_steps / 2;
        let mut q = at(Phase::Fill, 0.5, half, 0);
        let share = p.fill_share_done(p.fill_periods_done(0.5, Some(half as f64)));
        // Every particle free: the fill's work grows as the bed, about f².
        assert!(share > 0.2 && share < 0.3, "{share}");
        let predicted_so_far = p.fill_particle_steps * share;
        q.particle_steps = Some((0.5 * predicted_so_far) as u64);
        q.wall_time_s = Some(30.0);
        let r = remainder(&p, Some(&q), 5e6);
        let dense = 700.0 * (p.settle_steps + p.compress_steps + p.measure_steps) as f64;
        let fill_left = 0.5 * p.fill_particle_steps * (1.0 - share);
        let expected = fill_left / p.fill_rate_factor + dense;
        assert!(
            (r.work_left - expected).abs() <= 1e-6 * expected,
            "{} {expected}",
            r.work_left
        );
        // Too little of the fill seen: the model unscaled.
        let mut early = at(Phase::Fill, 0.1, 5_000, 0);
        early.particle_steps = Some(1);
        early.wall_time_s = Some(30.0);
        let r = remainder(&p, Some(&early), 5e6);
        let share = p.fill_share_done(p.fill_periods_done(0.1, Some(5_000.0)));
        assert!(share < MIN_FILL_SHARE);
        let expected = p.fill_particle_steps * (1.0 - share) / p.fill_rate_factor + dense;
        assert!((r.work_left - expected).abs() <= 1e-6 * expected);
    }

    /// The model's share of the fill: all of it at the end, about f²
    /// without a held bed, linear once the held depth is reached.
    #[test]
    fn the_fill_share_follows_the_free_batches() {
        let mut p = drop_plan();
        p.fill_batches = 100.0;
        p.fill_free_batches = f64::INFINITY;
        assert_eq!(p.fill_share_done(100.0), 1.0);
        assert_eq!(p.fill_share_done(0.0), 0.0);
        let half = p.fill_share_done(50.0);
        assert!(
            (half - 50.0 * 51.0 / (100.0 * 101.0)).abs() < 1e-12,
            "{half}"
        );
        // Half a period: half of that period's particle-steps.
        let between = p.fill_share_done(50.5) - half;
        assert!((between - 0.5 * 51.0 / (50.0 * 101.0)).abs() < 1e-12);
        p.fill_free_batches = 10.0;
        let a = p.fill_share_done(50.0) - p.fill_share_done(40.0);
        let b = p.fill_share_done(90.0) - p.fill_share_done(80.0);
        assert!((a - b).abs() < 1e-12, "{a} {b}");
    }

    /// The correction scales each dense phase and the particle-steps with
    /// it; none leaves the plan as it was.
    #[test]
    fn the_correction_scales_the_dense_phases() {
        let p = drop_plan();
        let mut q = p.clone();
        correct_phases(&mut q, [1.0; 3]);
        assert_eq!(q, p);
        correct_phases(&mut q, [0.5, 2.0, 0.25]);
        assert_eq!(q.settle_steps, (p.settle_steps as f64 * 0.5).round() as u64);
        assert_eq!(q.compress_steps, p.compress_steps * 2);
        assert_eq!(
            q.measure_steps,
            (p.measure_steps as f64 * 0.25).round() as u64
        );
        assert_eq!(q.fill_steps, p.fill_steps);
        let dense = (q.settle_steps + q.compress_steps + q.measure_steps) as f64;
        assert_eq!(q.particle_steps, p.fill_particle_steps + 700.0 * dense);
        // Without finished runs, corrected_plan is the plan.
        let spec = {
            let mut s = RunSpec::paper(Domain::ThreeD, 0.53, 1);
            s.fill = Fill::Drop;
            s.n = ParticleCount::Count(700);
            s.width_over_length = Some(6.0);
            s
        };
        assert_eq!(corrected_plan(&spec, 2, &Rates::built_in()), Some(p));
    }

    /// The periods gone by: the drop's from its steps, the pour's from its
    /// batches inserted, the latest half gone.
    #[test]
    fn the_fill_periods_come_from_the_steps_where_they_are_even() {
        let mut p = drop_plan();
        p.fill_batches = 6.5;
        p.fill_steps = 7_000;
        assert!(p.fill_even_periods);
        assert_eq!(p.fill_periods_done(0.9, Some(2_500.0)), 2.5);
        assert_eq!(p.fill_periods_done(0.9, Some(9_000.0)), 7.0);
        assert_eq!(p.fill_periods_done(0.5, None), 0.5 * 6.5 - 0.5);
        p.fill_even_periods = false;
        assert_eq!(p.fill_periods_done(0.5, Some(2_500.0)), 0.5 * 6.5 - 0.5);
        assert_eq!(p.fill_periods_done(0.0, Some(2_500.0)), 0.0);
    }
}
