//! What a run will cost before it starts (`campaign plan`): the predicted
//! N, time step, steps of each phase, particle-steps and hours, and
//! warnings. The models and their calibration are in docs/performance.md
//! ("Predicting a run"); every constant below says where it comes from.

use serde::Serialize;

use super::domain::{DomainGeometry, auto_particle_count, particle_measure};
use super::pour::{
    LARGEST_DRAWN_SPEED, impact_speed, largest_fall, slab_height, slab_solid_fraction,
};
use super::protocol::{HEIGHT_RULE, SpecRefused};
use super::spec::{Domain, Fill, GRAVITY, Measure, ParticleCount, RunSpec, SettleRule};
use crate::geometry::ShapeKind;

/// Particle-steps per second of one run on two threads of this project's
/// 2-core VM, by shape, after the pour (docs/performance.md, "Predicting a
/// run"): the paper-size runs of 2026-12-16 with the second performance
/// round's code, machine otherwise quiet: 3D stars Ψ = 0.419, D = 10 L,
/// 14,811 stars, 1.99 M/s; 2D crosses Ψ = 0.473, W = 30 L, 4,585 crosses,
/// 3.96 M/s. Both then scaled by how much faster the same whole run went
/// with the step's team of threads (2026-12-17, "Two threads: the step's
/// team"; the pour and the rest scaled alike, as the runs' totals do not
/// separate them): crosses 271.8 → 246.9 s (×1.10), stars 744.3 → 713.4 s
/// (×1.04).
/// Spheres from the sphere scene (22.4 M/s dense on 2026-12-14, 22.1 M/s
/// with the team, less where contacts are many; not measured in a whole
/// run).
pub fn rate_two_threads(shape: ShapeKind) -> f64 {
    match shape {
        ShapeKind::Sphere => 15e6,
        ShapeKind::Cross => 4.4e6,
        ShapeKind::Star => 2.1e6,
    }
}

/// How much faster one run goes on two threads than on one thread while
/// another run takes the other core (the way one-thread runs share a
/// machine), in wall time, on this project's 2-core VM (docs/performance.md,
/// "Two threads or two runs"), with the step's team of threads: 2D crosses
/// Ψ = 0.473, W = 30 L, 4,585 crosses, 247.1 s on 2 threads against 353.2
/// and 353.7 s two at once on 1 thread each (1.43); 3D stars Ψ = 0.419,
/// D = 10 L, 14,811 stars, estimated 1.39: before the team 744 s on 2
/// threads against 1,154 and 1,167 s (1.57), the team then made that run
/// 1.04× faster on 2 threads, and the 4,342-star run of the same table
/// 1.18× faster on one thread beside another (1.57 × 1.04 / 1.18; the
/// paper-size pair itself was not re-run).
/// Spheres from the sphere scene's one-thread and two-thread rates (12.7
/// and 22.1 M/s, 1.74; not measured in whole runs).
fn two_thread_speedup(shape: ShapeKind) -> f64 {
    match shape {
        ShapeKind::Sphere => 1.74,
        ShapeKind::Cross => 1.43,
        ShapeKind::Star => 1.39,
    }
}

/// Particle-steps per second of one run on `threads` threads of this
/// project's VM, after the pour; more than two threads were never
/// measured there and count as two.
pub fn rate(shape: ShapeKind, threads: usize) -> f64 {
    if threads >= 2 {
        rate_two_threads(shape)
    } else {
        rate_two_threads(shape) / two_thread_speedup(shape)
    }
}

/// Packing fraction of the poured bed, counted up to its highest point
/// (what the height rule and the pour's stop see), measured on pours
/// (docs/performance.md, "Predicting a run"): 3D stars 0.169 at Ψ = 0.419
/// (D = 10 L) and 0.266 at Ψ = 0.53 (D = 6 L), a power law `Ψ^1.93`
/// through both, at most 0.6; pseudo-2D boxes ×0.78 (measured 0.132 at
/// Ψ = 0.419, T = 2L, W = 30 L); 2D crosses 0.349 at Ψ = 0.473
/// (W = 30 L), linear up to 0.80 for discs.
/// Spheres: 0.60 (3D), 0.80 (2D), assumed.
pub fn bed_packing_fraction(domain: Domain, shape: ShapeKind, psi: f64) -> f64 {
    match (domain, shape) {
        (Domain::TwoD, ShapeKind::Sphere) => 0.80,
        (Domain::TwoD, _) => (0.349 + 0.856 * (psi - 0.473)).clamp(0.2, 0.80),
        (_, ShapeKind::Sphere) => 0.60,
        (Domain::ThreeD, _) => (0.266 * (psi / 0.53).powf(1.93)).min(0.6),
        (_, _) => 0.78 * (0.266 * (psi / 0.53).powf(1.93)).min(0.6),
    }
}

/// Solid fraction the placer reaches in a slab before a particle fails its
/// tries (random sequential addition saturates), measured: 3D stars 0.042
/// at Ψ = 0.419 and 0.077 at Ψ = 0.53, i.e. `0.38 Ψ^2.5` (0.38 the jamming
/// limit of random sequential addition of spheres), ×0.72 in the thin
/// pseudo-2D boxes (measured 0.031 at Ψ = 0.419, T = 2L); 2D crosses 0.173
/// at Ψ = 0.473, `0.55 Ψ^1.55` (0.55 for discs).
fn slab_fill_reached(domain: Domain, psi: f64) -> f64 {
    match domain {
        Domain::TwoD => 0.55 * psi.powf(1.55),
        Domain::ThreeD => 0.38 * psi.powf(2.5),
        Domain::Pseudo2dT1 | Domain::Pseudo2dT2 => 0.72 * 0.38 * psi.powf(2.5),
    }
}

/// Time from one batch to the next [s]: the free fall through the slab
/// (measured 0.23 s for a 0.25 m slab: the batch lands as its top particles
/// leave the slab).
fn batch_period(slab: f64) -> f64 {
    (2.0 * slab / GRAVITY).sqrt() + 0.01
}

/// Settling to rest after the last batch [s] (rest rule; the paper's time
/// caps it).
const REST_SETTLE_TIME: f64 = 0.3;

/// Settling after a fill that held the deep bed, per metre of fill
/// height [s/m]: released, the deep bed compacts under the weight poured
/// onto it while it was held. Measured: 2D crosses Ψ = 0.473, W = 30 L,
/// 2.07 s for a 3.77 m fill (0.55 s/m); stars Ψ = 0.419, 3D D = 10 L,
/// 0.44 s for 1.36 m (0.32 s/m), pseudo-2D T = 2L, 0.92 s for 3.74 m
/// (0.25 s/m): stars take the mean of their two, 0.28 s/m.
fn released_settle_time_per_metre(shape: ShapeKind) -> f64 {
    match shape {
        ShapeKind::Star => 0.28,
        ShapeKind::Cross | ShapeKind::Sphere => 0.55,
    }
}

/// Rate of the pour's fill over the dense rate, per free particle-step:
/// falling batches rebuild the neighbour list often, and the held particles
/// still cost a byte each in the passes. Measured within the runs of
/// [`rate_two_threads`]: 3D stars, the fill's 7.0 × 10⁸ free
/// particle-steps in 416 s (1.69 M/s) against 1.99 M/s for the rest of
/// the run, 0.85; 2D crosses, 3.15 against 3.96 M/s, 0.79 (0.53 before the
/// packed held flags: the 2D bed is deep, most of it held).
pub fn fill_rate_factor(shape: ShapeKind) -> f64 {
    match shape {
        ShapeKind::Star => 0.85,
        ShapeKind::Cross | ShapeKind::Sphere => 0.79,
    }
}

/// Compression: the wall travels the gap and the bed's compaction,
/// measured as 3.6 % of the bed height (3D stars, Ψ = 0.53, 180 N).
const COMPACTION: f64 = 0.036;

/// Particles stepped during the fill over the mean of the free fraction's
/// model. Crosses: without freezing, `(B + 1)/(2B)` ≈ 0.5 of the final N
/// against a measured 0.57 (a batch also waits on the bed's settling; 2D,
/// Ψ = 0.473, W = 30 L), so 1.14. Stars, from the two paper-size pours
/// with the deep bed held (Ψ = 0.419): the model at 1.14 gave free
/// fractions of 0.191 (3D D = 10 L) and 0.066 (pseudo-2D T = 2L) against
/// measured 0.154 and 0.048, i.e. 0.92 and 0.82: their mean, 0.87 (why
/// stars differ from crosses here was not looked into).
fn present_over_mean(shape: ShapeKind) -> f64 {
    match shape {
        ShapeKind::Star => 0.87,
        ShapeKind::Cross | ShapeKind::Sphere => 1.14,
    }
}

/// Mean over the `batches` of the fraction of the final N that moves while
/// a batch lands: batch `k` lands on `k − 1` batches, of which those within
/// `free_depth` [m] of the top of a bed `bed` [m] high (in the end) are
/// free, as is the batch itself.
fn free_fraction(batches: f64, bed: f64, free_depth: f64) -> f64 {
    let b = batches.max(1.0) as u64;
    let free_batches = free_batches(batches, bed, free_depth);
    (1..=b).map(|k| (k as f64).min(free_batches)).sum::<f64>() / (b * b) as f64
}

/// Batches that move while one lands: those within `free_depth` [m] of the
/// top of a bed `bed` [m] high built by `batches`, and the batch itself;
/// infinite where nothing is held (`free_depth` 0).
fn free_batches(batches: f64, bed: f64, free_depth: f64) -> f64 {
    if free_depth > 0.0 {
        1.0 + free_depth / (bed / batches.max(1.0))
    } else {
        f64::INFINITY
    }
}

/// The equilibrium servo until the packing is static [s] (measured 0.36 s
/// for 1,831 stars; the cap bounds it).
const EQUILIBRIUM_TIME: f64 = 0.35;

/// The prediction for one run.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct RunPlan {
    /// Particles (for `n = "auto"` with the pour: the predicted outcome).
    pub n: u64,
    pub dt_s: f64,
    pub fill_steps: u64,
    pub settle_steps: u64,
    pub compress_steps: u64,
    pub measure_steps: u64,
    pub particle_steps: f64,
    /// Of `particle_steps`, the fill's (free particles only) [-].
    pub fill_particle_steps: f64,
    /// Wall time with `threads` threads [h]: [`RunPlan::work`] over the
    /// built-in rate ([`rate`]); `campaign plan` puts this machine's rate
    /// in its place ([`crate::campaign::rates`]).
    pub hours: f64,
    /// Height of the fill [m] (the lattice, or the bed the pour builds).
    pub fill_height_m: f64,
    /// Largest predicted impact speed [m/s].
    pub impact_speed_m_s: f64,
    /// Largest overlap an impact at that speed gives, over d [-].
    pub impact_overlap_over_d: f64,
    /// Particle weight over the target force [-].
    pub weight_over_load: f64,
    pub warnings: Vec<String>,
    /// The fill's batches in the model [-] (1 without a fill).
    #[serde(skip)]
    pub fill_batches: f64,
    /// Batches that move while the next one lands (infinite: every
    /// particle free) [-].
    #[serde(skip)]
    pub fill_free_batches: f64,
    /// [`fill_rate_factor`] of the run's shape [-].
    #[serde(skip)]
    pub fill_rate_factor: f64,
}

impl RunPlan {
    /// The run's cost in particle-steps of the dense phases [-]: the
    /// fill's particle-steps count `1 / fill_rate_factor` each, as they go
    /// slower. Hours are this over a rate of the dense phases.
    pub fn work(&self) -> f64 {
        self.particle_steps - self.fill_particle_steps
            + self.fill_particle_steps / self.fill_rate_factor
    }

    /// Hours at `rate` [particle-steps/s of the dense phases] [h].
    pub fn hours_at(&self, rate: f64) -> f64 {
        self.work() / rate / 3600.0
    }

    /// The share of the fill's particle-steps done once a fraction
    /// `fraction` of its batches has landed, in the model (batch `k` moves
    /// `min(k, free batches)` batches) [-].
    pub fn fill_share_done(&self, fraction: f64) -> f64 {
        let b = self.fill_batches.max(1.0);
        let f = self.fill_free_batches.max(1.0);
        // Σ_{k ≤ m} min(k, f), continuous in m.
        let sum = |m: f64| {
            if m <= f {
                0.5 * m * (m + 1.0)
            } else {
                0.5 * f * (f + 1.0) + f * (m - f)
            }
        };
        (sum(fraction.clamp(0.0, 1.0) * b) / sum(b)).clamp(0.0, 1.0)
    }
}

/// Predict a run on `threads` threads.
pub fn plan(spec: &RunSpec, threads: usize) -> Result<RunPlan, SpecRefused> {
    let problems = spec.problems();
    if !problems.is_empty() {
        return Err(SpecRefused(problems));
    }
    let t = spec.template().map_err(|e| SpecRefused(vec![e]))?;
    let g = DomainGeometry::of(spec, &t);
    let dt = spec.time_step();
    let shape = spec.shape();
    let p = spec.polydispersity();
    let d = t.diameter;
    let largest = (1.0 + p) * t.length();
    let phi = bed_packing_fraction(spec.domain, shape, t.psi);
    let mean_scale = if spec.domain.is_planar() {
        1.0 + p * p / 3.0
    } else {
        1.0 + p * p
    };
    let per_height = g.cross_section() * phi / (particle_measure(spec.domain, &t) * mean_scale);
    let steps = |seconds: f64| (seconds / dt).ceil() as u64;
    let mut fill_batches = 1.0;
    let mut fill_free_batches = f64::INFINITY;
    let (n, bed_height, fill_height, fill_steps, fill_particle_steps, impact) = match spec.fill {
        Fill::Pour | Fill::Drop => {
            let bed = match spec.n {
                ParticleCount::Auto => HEIGHT_RULE * g.width * 1.08,
                ParticleCount::Count(n) => n as f64 / per_height,
            };
            let n = (bed * per_height).ceil().max(1.0) as u64;
            let slab = slab_height(largest, d, GRAVITY);
            let slab_phi =
                slab_solid_fraction(spec, &t, &g).min(slab_fill_reached(spec.domain, t.psi));
            let batches = (bed * phi / (slab * slab_phi)).ceil().max(1.0);
            let fall = largest_fall(largest, d, GRAVITY);
            let fill_steps = steps(batches * batch_period(slab));
            // The bed grows batch by batch; with the deep bed held fixed,
            // only the batches within the freeze depth of the top move.
            let free_depth = spec.freeze_depth() * largest;
            let fill_ps = present_over_mean(shape)
                * free_fraction(batches, bed, free_depth)
                * n as f64
                * fill_steps as f64;
            fill_batches = batches;
            fill_free_batches = free_batches(batches, bed, free_depth);
            let top = bed + slab;
            (
                n,
                bed,
                top,
                fill_steps,
                fill_ps,
                // The drawn velocity (≤ 0.25 m/s) on top of the drop speed.
                spec.drop_speed()
                    .map_or(impact_speed(fall, GRAVITY), |v| v + LARGEST_DRAWN_SPEED),
            )
        }
        Fill::Lattice => {
            let n = match spec.n {
                ParticleCount::Count(n) => n,
                ParticleCount::Auto => auto_particle_count(spec, &t, &g),
            };
            let (_, h) = g.lattice(n as usize);
            (
                n,
                n as f64 / per_height,
                h,
                0,
                0.0,
                (2.0 * GRAVITY * h).sqrt(),
            )
        }
    };
    let paper_settle = 3.0 * (2.0 * fill_height / GRAVITY).sqrt();
    let settle_time = match spec.settle {
        SettleRule::Paper => paper_settle,
        SettleRule::Rest | SettleRule::EarlyStop => {
            let released = match spec.fill {
                Fill::Pour | Fill::Drop if spec.freeze_depth() > 0.0 => {
                    released_settle_time_per_metre(spec.shape()) * fill_height
                }
                _ => 0.0,
            };
            REST_SETTLE_TIME.max(released).min(paper_settle)
        }
    };
    let settle_steps = steps(settle_time);
    let compress_steps = steps((COMPACTION * bed_height + 0.1 * d) / spec.compression_speed);
    let measure_steps = match spec.measure {
        Measure::Equilibrium => steps(EQUILIBRIUM_TIME.min(spec.equilibrium_cap)),
        Measure::FirstReach => steps(spec.hold_time),
    };
    let particle_steps =
        fill_particle_steps + n as f64 * (settle_steps + compress_steps + measure_steps) as f64;
    let rate = rate(shape, threads);
    let weight = n as f64 * t.mass(spec.material.density, 1.0) * mean_scale * GRAVITY;
    let weight_over_load = weight / spec.target_force;
    let overlap = spec.impact_overlap(&t, impact) / d;
    let mut warnings = Vec::new();
    if spec.fill == Fill::Lattice && impact > 3.0 {
        warnings.push(format!(
            "impact speed up to {impact:.1} m/s (over 3 m/s): the lattice's packing forms by impacts, 20–60 m/s at the paper's sizes; fill = \"drop\" gives the stream of a lattice that runs, at any size"
        ));
    }
    if overlap > 0.25 {
        warnings.push(format!(
            "impacts at {impact:.1} m/s give overlaps of about {overlap:.2} d, {} the simulator's guard of 0.5 d",
            if overlap > 0.5 { "beyond" } else { "near" }
        ));
    }
    if weight_over_load > 0.5 {
        warnings.push(format!(
            "the particles weigh {weight_over_load:.2} × the target force: the load is not small against gravity"
        ));
    }
    Ok(RunPlan {
        n,
        dt_s: dt,
        fill_steps,
        settle_steps,
        compress_steps,
        measure_steps,
        particle_steps,
        fill_particle_steps,
        hours: (particle_steps - fill_particle_steps
            + fill_particle_steps / fill_rate_factor(shape))
            / rate
            / 3600.0,
        fill_height_m: fill_height,
        impact_speed_m_s: impact,
        impact_overlap_over_d: overlap,
        weight_over_load,
        warnings,
        fill_batches,
        fill_free_batches,
        fill_rate_factor: fill_rate_factor(shape),
    })
}
