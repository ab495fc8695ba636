//! `campaign calibrate`'s measurement: this machine's particle-step rates
//! for spheres, crosses and stars on 1 and 2 threads, in at most about a
//! minute. Each shape's scene (a few hundred particles, the tool's default
//! protocol with a lattice fill, settled for at most [`SETTLE_WALL_S`] of
//! wall time) is stepped [`TIMED_STEPS`] steps on 1 and on 2 threads, with
//! as many copies of it at once as the worker pool would run (`cores /
//! threads`, at most [`MAX_AT_ONCE`]), so that a one-thread rate is that of
//! a run beside others, as a pool runs them. Wall clock; the rates are
//! those of a settled bed, the dense phases' rate the plan divides by.

use std::time::Instant;

use super::calibration::{CalibratedRate, Calibration};
use super::guard::cores;
use super::store::now_ms;
use granular_physics::geometry::ShapeKind;
use granular_physics::run::protocol::PackingRun;
use granular_physics::run::spec::{Domain, Fill, ParticleCount, RunSpec, SettleRule};

/// Wall time each scene may settle before it is timed [s].
pub const SETTLE_WALL_S: f64 = 8.0;

/// Steps timed per scene and thread count [-].
pub const TIMED_STEPS: u64 = 2_000;

/// Copies of a scene stepped at once, at most.
pub const MAX_AT_ONCE: usize = 4;

/// The scene of `shape`: stars in the 3D cylinder (Ψ = 0.53, D = 6 L),
/// crosses in the 2D box (Ψ = 0.585, W = 15 L), spheres in the 3D
/// cylinder (D = 8 d), 400 particles each, on a lattice, settled to rest.
pub fn scene(shape: ShapeKind) -> RunSpec {
    let (domain, psi, width) = match shape {
        ShapeKind::Star => (Domain::ThreeD, 0.53, 6.0),
        ShapeKind::Cross => (Domain::TwoD, 0.585, 15.0),
        ShapeKind::Sphere => (Domain::ThreeD, 1.0, 8.0),
    };
    let mut spec = RunSpec::paper(domain, psi, 1);
    spec.shape = Some(shape);
    spec.n = ParticleCount::Count(400);
    spec.fill = Fill::Lattice;
    spec.settle = SettleRule::EarlyStop;
    spec.width_over_length = Some(width);
    spec
}

/// Measure this machine (`host`); `say` is told each step as it goes.
pub fn calibrate(host: &str, say: &mut dyn FnMut(&str)) -> Result<Calibration, String> {
    let mut rates = Vec::new();
    for shape in [ShapeKind::Sphere, ShapeKind::Cross, ShapeKind::Star] {
        let spec = scene(shape);
        let mut bed = PackingRun::new(&spec, 2)
            .map_err(|e| format!("the {} scene does not start: {e}", shape.name()))?;
        let settling = Instant::now();
        while bed.state.compress_start.is_none() && settling.elapsed().as_secs_f64() < SETTLE_WALL_S
        {
            bed.advance(500)
                .map_err(|e| format!("the {} scene failed while settling: {e}", shape.name()))?;
        }
        let settled = bed.state.compress_start.is_some();
        let state = bed.sim.dynamic_state();
        let particles = bed.sim.len();
        for threads in [1usize, 2] {
            let at_once = (cores() / threads).clamp(1, MAX_AT_ONCE);
            let mut copies = Vec::with_capacity(at_once);
            for _ in 0..at_once {
                let mut run = PackingRun::new(&spec, threads)
                    .map_err(|e| format!("the {} scene does not start: {e}", shape.name()))?;
                run.sim.disable_stage_timers();
                run.sim
                    .restore(state.clone())
                    .map_err(|e| format!("the {} scene does not restore: {e}", shape.name()))?;
                copies.push(run.sim);
            }
            let seconds: Vec<Result<f64, String>> = std::thread::scope(|s| {
                let handles: Vec<_> = copies
                    .iter_mut()
                    .map(|sim| {
                        s.spawn(move || {
                            let t = Instant::now();
                            sim.run(TIMED_STEPS).map_err(|e| e.to_string())?;
                            Ok(t.elapsed().as_secs_f64())
                        })
                    })
                    .collect();
                handles
                    .into_iter()
                    .map(|h| h.join().unwrap_or_else(|_| Err("a scene panicked".into())))
                    .collect()
            });
            let seconds: Vec<f64> = seconds
                .into_iter()
                .collect::<Result<_, _>>()
                .map_err(|e| format!("the {} scene failed: {e}", shape.name()))?;
            let mean_rate = seconds
                .iter()
                .map(|s| (particles as u64 * TIMED_STEPS) as f64 / s.max(1e-9))
                .sum::<f64>()
                / seconds.len() as f64;
            let slowest = seconds.iter().cloned().fold(0.0, f64::max);
            say(&format!(
                "{}: {particles} particles{}, {TIMED_STEPS} steps on {threads} thread{} ({at_once} at once): {:.2} M particle-steps/s each",
                shape.name(),
                if settled {
                    ", settled"
                } else {
                    " (settling cut at its wall-time limit)"
                },
                if threads == 1 { "" } else { "s" },
                mean_rate / 1e6
            ));
            rates.push(CalibratedRate {
                shape,
                threads,
                runs_at_once: at_once,
                particles,
                settled,
                steps: TIMED_STEPS,
                seconds: slowest,
                particle_steps_per_s: mean_rate,
            });
        }
    }
    let now = now_ms();
    Ok(Calibration {
        host: host.to_string(),
        measured: super::display::utc(now),
        measured_ms: now,
        code_version: granular_stamp::CODE_VERSION.to_string(),
        rates,
    })
}
