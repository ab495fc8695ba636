//! What a run will cost before it starts (`campaign plan`): the predicted
//! N, time step, steps of each phase, particle-steps and hours, and
//! warnings. The models and their calibration are in docs/performance.md
//! ("Predicting a run"); every constant below says where it comes from.

use serde::Serialize;

use super::domain::{DomainGeometry, auto_particle_count, particle_measure};
use super::pour::{
    LARGEST_DRAWN_SPEED, impact_speed, largest_fall, slab_height, slab_solid_fraction, throw_speed,
};
use super::protocol::{HEIGHT_RULE, SpecRefused};
use super::spec::{
    Domain, Fill, GRAVITY, Measure, PAPER_TARGET_FORCE, ParticleCount, RunSpec, SettleRule,
};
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

/// Packing fraction of the compressed bed the drop and the lattice build
/// (both by single impacts at 4–7 m/s, denser than the pour's bed in 2D),
/// under the load, in a domain `width_over_length` L wide.
///
/// 3D stars: the median `packing_fraction` of finished runs at two
/// cylinder diameters, [`STARS_3D_D6`] and [`STARS_3D_D10`], each
/// interpolated linearly in Ψ (extended along its end segments), and
/// between them linearly in `L / D` (the wall's layer of looser packing
/// takes a share of the cross-section ∝ L / D); outside the two diameters
/// the nearer table, not extrapolated: the demo's beds in D = 5 L
/// (`n = "auto"`, 2026-12-20 and 12-25) held 3–5 % more stars than the
/// D = 6 L table gives, where a wall effect ∝ L / D would give fewer.
/// 2D crosses (W = 15 L,
/// docs/results/equivalence/): 0.594 at Ψ = 0.585 and 0.771 at 0.754,
/// linear, at most 0.84. Pseudo-2D boxes and spheres were not measured:
/// the pour's ([`bed_packing_fraction`]).
pub fn dense_bed_packing_fraction(
    domain: Domain,
    shape: ShapeKind,
    psi: f64,
    width_over_length: f64,
) -> f64 {
    match (domain, shape) {
        (Domain::TwoD, ShapeKind::Cross) => {
            (0.594 + (0.771 - 0.594) / (0.754 - 0.585) * (psi - 0.585)).clamp(0.2, 0.84)
        }
        (Domain::ThreeD, ShapeKind::Star | ShapeKind::Cross) => {
            let (narrow, wide) = (
                piecewise_linear(&STARS_3D_D6, psi),
                piecewise_linear(&STARS_3D_D10, psi),
            );
            let towards_wide =
                ((1.0 / 6.0 - 1.0 / width_over_length) / (1.0 / 6.0 - 1.0 / 10.0)).clamp(0.0, 1.0);
            (narrow + (wide - narrow) * towards_wide).clamp(0.05, 0.64)
        }
        _ => bed_packing_fraction(domain, shape, psi),
    }
}

/// 3D stars in a cylinder of D = 6 L, (Ψ, packing fraction) of the
/// compressed bed: the medians of the drop, held-drop, lattice and literal
/// runs of docs/results/equivalence/ (2026-12-19; 11–20 runs each, all
/// within ±0.01). Their plan's bed heights came within 4 % of the runs'
/// compressed heights (86 runs).
const STARS_3D_D6: [(f64, f64); 4] = [(0.419, 0.146), (0.53, 0.293), (0.702, 0.468), (0.86, 0.579)];

/// 3D stars in the paper's cylinder, D = 10 L: the medians over the three
/// seeds of the paper campaign's drop runs (docs/results/paper/, the 15
/// runs of 2026-12-20 to 12-22; the seeds within ±0.003), 3–12 % denser
/// than at D = 6 L. (With the D = 6 L table alone the plan's N was 7–11 %
/// short of these runs'.) Ψ below 0.53 follows the end segment until the
/// campaign's runs there finish.
const STARS_3D_D10: [(f64, f64); 5] = [
    (0.53, 0.329),
    (0.619, 0.427),
    (0.702, 0.497),
    (0.86, 0.598),
    (0.995, 0.622),
];

/// The linear interpolation of `points` (sorted by x) at `x`, extended
/// along the end segments.
fn piecewise_linear(points: &[(f64, f64)], x: f64) -> f64 {
    let i = points
        .windows(2)
        .position(|w| x <= w[1].0)
        .unwrap_or(points.len() - 2);
    let ((x0, y0), (x1, y1)) = (points[i], points[i + 1]);
    y0 + (y1 - y0) * (x - x0) / (x1 - x0)
}

/// Solid fraction the placer reaches in a slab before a particle fails its
/// tries (random sequential addition saturates), measured: 3D stars 0.042
/// at Ψ = 0.419 and 0.077 at Ψ = 0.53, i.e. `0.38 Ψ^2.5` (0.38 the jamming
/// limit of random sequential addition of spheres), ×0.72 in the thin
/// pseudo-2D boxes (measured 0.031 at Ψ = 0.419, T = 2L); 2D crosses
/// 0.175, whatever Ψ: 0.173 at Ψ = 0.473 (pour, W = 30 L), and the drop's
/// batches at W = 15 L (docs/results/equivalence/): 8 batches of 730 at
/// Ψ = 0.754, where the lattice's solid fraction (0.203) would give 7,
/// i.e. 0.16–0.185, and at least 0.17 at Ψ = 0.585 (the former
/// `0.55 Ψ^1.55` gave 0.355 at 0.754). Discs: 0.55, assumed (the jamming
/// limit of random sequential addition of discs).
fn slab_fill_reached(domain: Domain, shape: ShapeKind, psi: f64) -> f64 {
    match (domain, shape) {
        (Domain::TwoD, ShapeKind::Sphere) => 0.55,
        (Domain::TwoD, _) => 0.175,
        (Domain::ThreeD, _) => 0.38 * psi.powf(2.5),
        (Domain::Pseudo2dT1 | Domain::Pseudo2dT2, _) => 0.72 * 0.38 * psi.powf(2.5),
    }
}

/// Pour: time from one batch to the next [s]: the free fall through the
/// slab (measured 0.23 s for a 0.25 m slab: the batch lands as its top
/// particles leave the slab).
fn batch_period(slab: f64) -> f64 {
    (2.0 * slab / GRAVITY).sqrt() + 0.01
}

/// Drop: time a particle thrown from the top of the slab takes to reach
/// the lowest point of the bed below it, at `drop_speed` [s] (the fill's
/// own `batch_fall_time`: `h = v₀ t + ½ g t²` over the largest fall `h`,
/// `v₀` the throw speed). 0.088 s at the equivalence sizes.
fn drop_fall_time(largest: f64, d: f64, drop_speed: f64) -> f64 {
    let fall = largest_fall(largest, d, GRAVITY);
    let v0 = throw_speed(drop_speed, fall, GRAVITY);
    ((v0 * v0 + 2.0 * GRAVITY * fall).sqrt() - v0) / GRAVITY
}

/// Drop: steps from the end of a batch's fall to the next batch [-]: the
/// fill looks every 50 steps whether the batch has landed (every particle
/// touched, none faster than 1 m/s). Measured over the 60 drop runs of
/// docs/results/equivalence/ (2026-12-19): each run's fill time over its
/// batches less [`drop_fall_time`], median 2.9 looks (quartiles 1.1 and
/// 8.4), so 3 looks; the period is then within 1 % of the measured for
/// 27 of the runs, within 5 % for 53, and at most 13 % short.
const DROP_LANDING_STEPS: u64 = 150;

/// Pour: settling to rest after the last batch [s] (rest rule; the paper's
/// time caps it). The pour's, unchanged (no pour in the archives of
/// 2026-12-19 to check it on).
const REST_SETTLE_TIME: f64 = 0.3;

/// Drop and lattice: settling to rest after the last impact, over the
/// time `v/g` of the impact speed `v` [-] (a bouncing particle's rebounds
/// last about `v/g`, and with the contacts' damping the bed comes to rest
/// within a fraction of it). Measured on the runs of
/// docs/results/equivalence/ that came to rest (2026-12-19): the free
/// drop's settle time over `(4 + 0.25 m/s)/g` and the lattice's (the
/// default's, lattice5) after the top layer's fall, over `√(2 g h)/g`:
/// median 0.40 (quartiles 0.38 and 0.48; 37 runs: 0.17 s after a drop,
/// 0.28 s after the lattice's 6.9 m/s impacts). A run whose bed never
/// comes to rest runs to the paper's time (4 of the 70 runs with the
/// rest rule; the plan cannot tell them beforehand).
const REST_AFTER_IMPACT: f64 = 0.40;

/// Drop with the deep bed held (`freeze_depth` > 0): settling after the
/// release, per metre of bed height, on top of [`REST_AFTER_IMPACT`]
/// [s/m]. Measured on the held drop's runs (equiv-drop, 2026-12-19): 2D
/// crosses 0.14 s/m (median of 10, quartiles 0.075 and 0.163; beds of
/// 0.48 and 0.72 m); 3D stars 0.01 s/m, nil within the scatter (15
/// runs, beds of 0.14 m), so 0.
fn drop_released_settle_per_metre(shape: ShapeKind) -> f64 {
    match shape {
        ShapeKind::Star => 0.0,
        ShapeKind::Cross | ShapeKind::Sphere => 0.14,
    }
}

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

/// Rate of the fill over the dense rate, per free particle-step: falling
/// batches rebuild the neighbour list often, and the held particles still
/// cost a byte each in the passes. The pour, measured within the runs of
/// [`rate_two_threads`]: 3D stars, the fill's 7.0 × 10⁸ free
/// particle-steps in 416 s (1.69 M/s) against 1.99 M/s for the rest of
/// the run, 0.85; 2D crosses, 3.15 against 3.96 M/s, 0.79 (0.53 before the
/// packed held flags: the 2D bed is deep, most of it held). The drop,
/// from the run logs of docs/results/equivalence/ (the wall time at the
/// fill's end interpolated between the 10 s progress lines; one thread
/// each, two runs at once on a loaded 2-core VM, so only the ratio within
/// a run counts): free drop, 3D stars median 0.87 (20 runs, 0.69–1.07),
/// the pour's 0.85 kept; 2D crosses 1.05 (10 runs, 0.86–1.68): 1 (a
/// shallow bed of few particles, none held). Since the skins by speed
/// (2026-12-22; docs/performance.md, "Skins by speed") the drop's falling
/// stars no longer make the list stale every few steps: a pseudo-2D
/// T = 2L drop of 2,254 stars (Ψ = 0.53, W = 10 L, one thread, loaded)
/// ran its fill at 1.12 × the rate of its dense phases (4.29 × 10⁸
/// particle-steps in 411 s against 5.56 × 10⁷ in 60 s), where the binary
/// before took 1.37 × as long over the same fill (0.85 × 1.37 = 1.16): 1.1.
/// The pour and the lattice were not measured again.
pub fn fill_rate_factor(shape: ShapeKind, fill: Fill) -> f64 {
    match (shape, fill) {
        (ShapeKind::Star, Fill::Drop) => 1.1,
        (ShapeKind::Star, Fill::Pour | Fill::Lattice) => 0.85,
        (ShapeKind::Cross | ShapeKind::Sphere, Fill::Drop) => 1.0,
        (ShapeKind::Cross | ShapeKind::Sphere, Fill::Pour | Fill::Lattice) => 0.79,
    }
}

/// [`pressure_over_paper`] above which the plan warns [-]: the 2D runs at
/// half the paper's width under its full force (2 ×) come through; a 3D
/// run of Ψ = 0.53 in a cylinder 5 L across under 500 N (4 ×) stalled with
/// a contact at 0.4 d and 290 N on the wall (2026-12-22).
const PRESSURE_WARNING: f64 = 2.0;

/// The run's load over the paper's pressure on the same shape [-]: the
/// paper's 500 N push on a cylinder 10 L across (3D) or a box 30 L wide
/// (2D and pseudo-2D, whose depth the domain fixes), so a narrower domain
/// under the same force presses harder on every contact, by the area in
/// 3D, `(10 L / D)²`, and by the width elsewhere, `30 L / W`.
pub fn pressure_over_paper(spec: &RunSpec) -> f64 {
    let narrower = spec.domain.default_width_over_length() / spec.width_over_length();
    let exponent = if spec.domain == Domain::ThreeD { 2 } else { 1 };
    spec.target_force / PAPER_TARGET_FORCE * narrower.powi(exponent)
}

/// Compression: besides the gap (0.1 d), the top wall travels the
/// compaction of the bed under the load, this fraction of the bed height
/// [-], and [`WALL_ROUGHNESS`]. Fitted (relative least squares, the
/// roughness fixed) to the compression time × speed of the 81 finished
/// runs of docs/results/equivalence/ (2026-12-19; the time counts the
/// slowed wall as the full speed would): 3D stars 0.038 (61 runs: drop,
/// held drop, lattice, literal; the fit's error median −7 %, −46 % to
/// +53 %), 2D crosses 0.054 (20 drop runs; −3 %, −31 % to +34 %).
/// Pseudo-2D boxes were not measured: the 3D value. The bed height here
/// is the compressed one ([`dense_bed_packing_fraction`]); the pour keeps
/// [`POUR_COMPACTION`] of its bed up to the highest point.
fn compaction(domain: Domain) -> f64 {
    match domain {
        Domain::TwoD => 0.054,
        Domain::ThreeD | Domain::Pseudo2dT1 | Domain::Pseudo2dT2 => 0.038,
    }
}

/// Pour: the compression's travel besides the gap, this fraction of the
/// poured bed's height up to its highest point ([`bed_packing_fraction`])
/// [-], measured as 3.6 % (3D stars, Ψ = 0.53, 180 N; the 2D paper-size
/// pour's compression then took 29,006 steps against 40,096 planned).
/// Unchanged: no pour in the archives of 2026-12-19 to refit it on.
const POUR_COMPACTION: f64 = 0.036;

/// Drop and lattice: the top wall starts at the bed's highest point, which a
/// particle standing proud of the surface sets; the wall travels this
/// many largest particle lengths before it presses on the bed [-]. The
/// 3D fit of [`compaction`] with both free gave 0.15 (the 2D fit cannot
/// resolve it: its beds are 30 lengths high).
const WALL_ROUGHNESS: f64 = 0.15;

/// Pour: particles stepped during the fill over the mean of the free
/// fraction's model. Crosses: without freezing, `(B + 1)/(2B)` ≈ 0.5 of the final N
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

/// Pour: mean over the `batches` of the fraction of the final N that moves
/// while a batch lands: batch `k` lands on `k − 1` batches, of which those within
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

/// Drop: the mean over its `b = ⌈batches⌉` batches of the fraction of the
/// final N that moves while a batch lands [-]: batch `k` brings the
/// present particles to `min(k / batches, 1)` of N (the last batch is
/// the part left), of which those of the `k − free` deepest batches are
/// held. Measured on the free drop (docs/results/equivalence/): the
/// fill's particle-steps over N × its steps came within 3 % of this for
/// 21 of the 30 runs, within 10 % for all.
fn drop_present_fraction(batches: f64, free: f64) -> f64 {
    let b = batches.max(1.0);
    let n = b.ceil() as u64;
    (1..=n).map(|j| fill_present(j, b, free)).sum::<f64>() / n as f64
}

/// Drop with the deep bed held: the particles the fill holds are those
/// whose highest point lies `freeze_depth` largest lengths below the bed's
/// highest point, which stands above the batches' layers; the held depth
/// counts from this many largest lengths lower [-]. Fitted to the held
/// drop's fill particle-steps (equiv-drop, 2026-12-19, 25 runs; not
/// Ψ = 0.419, whose bed of 3 lengths never held a particle): 0.7 (the
/// error's median −0.3 %, rms 7 %).
const DROP_TOP_ABOVE_LAYERS: f64 = 0.7;

/// Drop: batches that move while one lands (infinite: every particle
/// free) [-]: the landing one and those within the held depth.
fn drop_free_batches(batches: f64, bed: f64, freeze_depth: f64, largest: f64) -> f64 {
    if freeze_depth > 0.0 {
        1.0 + (freeze_depth - DROP_TOP_ABOVE_LAYERS * largest).max(0.0) / (bed / batches.max(1.0))
    } else {
        f64::INFINITY
    }
}

/// The equilibrium servo until the packing is static, in collision times
/// of the lightest pair (the time step's unit: with `dt = "auto"` a
/// collision time is 25 steps) [-]; the cap bounds it. The servo ends
/// when the unbalanced force has relaxed, a matter of elastic waves, so
/// its length follows the contact time, not seconds. Measured on the 70
/// runs of docs/results/equivalence/ that measured the equilibrium
/// (2026-12-19): 3D stars median 96 (50 runs, quartiles 80 and 154), 2D
/// crosses 46 (20 runs, 28 and 168); pseudo-2D boxes not measured, the
/// 3D value. (Before: 0.35 s, from one run of 1,831 stars; these runs
/// took 1.4–145 ms.)
fn equilibrium_collision_times(domain: Domain) -> f64 {
    match domain {
        Domain::TwoD => 46.0,
        Domain::ThreeD | Domain::Pseudo2dT1 | Domain::Pseudo2dT2 => 96.0,
    }
}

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
    /// The fill's batches in the model [-] (1 without a fill): N over the
    /// particles of one batch, so the last batch is the part left; the
    /// fill has `⌈fill_batches⌉` of them.
    pub fill_batches: f64,
    /// Batches that move while the next one lands (infinite: every
    /// particle free) [-].
    #[serde(skip)]
    pub fill_free_batches: f64,
    /// Whether the fill's batch periods are even (the drop's), so that its
    /// steps tell the periods gone by ([`RunPlan::fill_periods_done`]).
    #[serde(skip)]
    pub fill_even_periods: bool,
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

    /// The fill's batch periods gone by [-] at `fraction` of its particles
    /// inserted (the run's progress), `steps` into the fill (`None`:
    /// unknown). The drop's periods are even (the thrown fall and the
    /// landing looks), so its steps tell them; otherwise the batches
    /// inserted do, the latest counted half gone (its particles move from
    /// their insertion, the progress line comes anywhere in its period).
    pub fn fill_periods_done(&self, fraction: f64, steps: Option<f64>) -> f64 {
        let b = self.fill_batches.max(1.0);
        match steps {
            Some(s) if self.fill_even_periods && self.fill_steps > 0 => {
                (s / (self.fill_steps as f64 / b.ceil())).clamp(0.0, b.ceil())
            }
            _ => (fraction.clamp(0.0, 1.0) * b - 0.5).clamp(0.0, b.ceil()),
        }
    }

    /// The share of the fill's particle-steps done once `periods` of its
    /// batch periods have gone by, in the model [-]: in period `j` the
    /// particles present are [`fill_present`]`(j)`.
    pub fn fill_share_done(&self, periods: f64) -> f64 {
        let b = self.fill_batches.max(1.0);
        let f = self.fill_free_batches.max(1.0);
        let last = b.ceil() as u64;
        let whole = periods.clamp(0.0, last as f64);
        let full = whole.floor() as u64;
        let done = (1..=full).map(|j| fill_present(j, b, f)).sum::<f64>()
            + (whole - full as f64) * fill_present(full + 1, b, f);
        let total = (1..=last).map(|j| fill_present(j, b, f)).sum::<f64>();
        (done / total).clamp(0.0, 1.0)
    }
}

/// Fraction of the final N that moves in the `j`-th batch period of a fill
/// of `batches` (not a whole number: the last batch is the part left)
/// with `free` batches moving while one lands [-]: `min(j / batches, 1)`
/// present, less the `j − free` deepest batches held.
fn fill_present(j: u64, batches: f64, free: f64) -> f64 {
    let j = j as f64;
    ((j / batches).min(1.0) - (j - free).max(0.0) / batches).max(0.0)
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
    let phi = match spec.fill {
        Fill::Pour => bed_packing_fraction(spec.domain, shape, t.psi),
        Fill::Drop | Fill::Lattice => {
            dense_bed_packing_fraction(spec.domain, shape, t.psi, spec.width_over_length())
        }
    };
    let mean_scale = if spec.domain.is_planar() {
        1.0 + p * p / 3.0
    } else {
        1.0 + p * p
    };
    let per_height = g.cross_section() * phi / (particle_measure(spec.domain, &t) * mean_scale);
    let steps = |seconds: f64| (seconds / dt).ceil() as u64;
    let mut fill_batches = 1.0;
    let mut fill_free_batches = f64::INFINITY;
    let fill_even_periods = spec.fill == Fill::Drop;
    let (n, bed_height, fill_height, fill_steps, fill_particle_steps, impact) = match spec.fill {
        Fill::Pour | Fill::Drop => {
            let bed = match spec.n {
                ParticleCount::Auto => HEIGHT_RULE * g.width * 1.08,
                ParticleCount::Count(n) => n as f64 / per_height,
            };
            let n = (bed * per_height).ceil().max(1.0) as u64;
            let slab = slab_height(largest, d, GRAVITY);
            let slab_phi =
                slab_solid_fraction(spec, &t, &g).min(slab_fill_reached(spec.domain, shape, t.psi));
            let exact_batches = (bed * phi / (slab * slab_phi)).max(1.0);
            let batches = exact_batches.ceil();
            let fall = largest_fall(largest, d, GRAVITY);
            // The bed grows batch by batch; with the deep bed held fixed,
            // only the batches within the freeze depth of the top move.
            let free_depth = spec.freeze_depth() * largest;
            let (fill_steps, present, free) = match spec.drop_speed() {
                Some(v) => {
                    let period = steps(drop_fall_time(largest, d, v)) + DROP_LANDING_STEPS;
                    let free = drop_free_batches(exact_batches, bed, free_depth, largest);
                    (
                        batches as u64 * period,
                        drop_present_fraction(exact_batches, free),
                        free,
                    )
                }
                None => (
                    steps(batches * batch_period(slab)),
                    present_over_mean(shape) * free_fraction(batches, bed, free_depth),
                    free_batches(batches, bed, free_depth),
                ),
            };
            let fill_ps = present * n as f64 * fill_steps as f64;
            fill_batches = exact_batches;
            fill_free_batches = free;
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
        SettleRule::Rest | SettleRule::EarlyStop => match spec.fill {
            Fill::Pour => {
                let released = if spec.freeze_depth() > 0.0 {
                    released_settle_time_per_metre(shape) * fill_height
                } else {
                    0.0
                };
                REST_SETTLE_TIME.max(released)
            }
            // The fill ends once the last batch has landed.
            Fill::Drop => {
                let released = if spec.freeze_depth() > 0.0 {
                    drop_released_settle_per_metre(shape) * bed_height
                } else {
                    0.0
                };
                REST_AFTER_IMPACT * impact / GRAVITY + released
            }
            // The top layer falls onto the bed first.
            Fill::Lattice => {
                (2.0 * (fill_height - bed_height).max(0.0) / GRAVITY).sqrt()
                    + REST_AFTER_IMPACT * impact / GRAVITY
            }
        }
        .min(paper_settle),
    };
    let settle_steps = steps(settle_time);
    let travel = match spec.fill {
        Fill::Pour => POUR_COMPACTION * bed_height,
        Fill::Drop | Fill::Lattice => {
            compaction(spec.domain) * bed_height + WALL_ROUGHNESS * largest
        }
    };
    let compress_steps = steps((0.1 * d + travel) / spec.compression_speed);
    let measure_steps = match spec.measure {
        Measure::Equilibrium => {
            // The collision time of the lightest pair: 20 of the largest
            // time step.
            let collision = 20.0 * spec.largest_time_step(&t);
            steps((equilibrium_collision_times(spec.domain) * collision).min(spec.equilibrium_cap))
        }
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
    let pressure = pressure_over_paper(spec);
    if pressure > PRESSURE_WARNING {
        warnings.push(format!(
            "{:.0} N on a domain {} L wide presses {pressure:.1} × as hard as the paper's {PAPER_TARGET_FORCE:.0} N on {} L: the overlaps under the top wall grow with it, and the wall stalls where one reaches 0.4 d; the paper's pressure is target_force = {:.0} N here (campaigns/demo.toml scales it so)",
            spec.target_force,
            spec.width_over_length(),
            spec.domain.default_width_over_length(),
            spec.target_force / pressure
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
            + fill_particle_steps / fill_rate_factor(shape, spec.fill))
            / rate
            / 3600.0,
        fill_height_m: fill_height,
        impact_speed_m_s: impact,
        impact_overlap_over_d: overlap,
        weight_over_load,
        warnings,
        fill_batches,
        fill_free_batches,
        fill_even_periods,
        fill_rate_factor: fill_rate_factor(shape, spec.fill),
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::run::result::RunResult;

    fn drop_spec(domain: Domain, psi: f64) -> RunSpec {
        let mut spec = RunSpec::paper(domain, psi, 1);
        spec.fill = Fill::Drop;
        spec.n = ParticleCount::Count(700);
        spec.width_over_length = Some(if domain == Domain::TwoD { 15.0 } else { 6.0 });
        spec
    }

    /// The drop's batches bring N/batches each (the last the part left);
    /// the held ones drop out of the count.
    #[test]
    fn the_drops_present_fraction_counts_whole_batches() {
        let free = drop_present_fraction(4.0, f64::INFINITY);
        assert!((free - (0.25 + 0.5 + 0.75 + 1.0) / 4.0).abs() < 1e-12);
        let partial = drop_present_fraction(3.5, f64::INFINITY);
        assert!((partial - (1.0 / 3.5 + 2.0 / 3.5 + 3.0 / 3.5 + 1.0) / 4.0).abs() < 1e-12);
        // Two batches free: the third and fourth move two batches' worth.
        let held = drop_present_fraction(4.0, 2.0);
        assert!((held - (0.25 + 0.5 + 0.5 + 0.5) / 4.0).abs() < 1e-12);
        assert_eq!(drop_present_fraction(1.0, f64::INFINITY), 1.0);
        // A held depth shallower than the top's stand: one batch moves.
        assert_eq!(drop_free_batches(10.0, 1.0, 0.5 * 0.1, 0.1), 1.0);
        assert_eq!(drop_free_batches(10.0, 1.0, 0.0, 0.1), f64::INFINITY);
        let f = drop_free_batches(10.0, 1.0, 3.0 * 0.1, 0.1);
        assert!((f - (1.0 + (0.3 - DROP_TOP_ABOVE_LAYERS * 0.1) / 0.1)).abs() < 1e-12);
    }

    /// The free drop's fill: whole batches of the thrown fall plus the
    /// landing looks, the present fraction of N each step; settling
    /// `REST_AFTER_IMPACT` of v/g; the measurement in collision times.
    #[test]
    fn the_drops_phases_follow_the_model() {
        let spec = drop_spec(Domain::ThreeD, 0.702);
        let p = plan(&spec, 1).unwrap();
        let t = spec.template().unwrap();
        let dt = spec.time_step();
        let largest = t.length();
        let period = (drop_fall_time(largest, t.diameter, 4.0) / dt).ceil() as u64 + 150;
        assert_eq!(p.fill_steps, p.fill_batches.ceil() as u64 * period);
        assert!(p.fill_free_batches.is_infinite());
        let present = p.fill_particle_steps / (700.0 * p.fill_steps as f64);
        assert!(present > 0.5 && present < 0.7, "{present}");
        assert_eq!(p.impact_speed_m_s, 4.25);
        let settle = REST_AFTER_IMPACT * 4.25 / GRAVITY;
        assert_eq!(p.settle_steps, (settle / dt).ceil() as u64);
        // dt = "auto" is 0.8 × t_col/20: 25 steps a collision time.
        assert!(
            (p.measure_steps as f64 - 96.0 * 25.0).abs() <= 1.0,
            "{}",
            p.measure_steps
        );
        let bed = p.fill_height_m - slab_height(largest, t.diameter, GRAVITY);
        let travel = 0.1 * t.diameter + 0.038 * bed + WALL_ROUGHNESS * largest;
        assert_eq!(
            p.compress_steps,
            (travel / spec.compression_speed / dt).ceil() as u64
        );
        let dense = 700.0 * (p.settle_steps + p.compress_steps + p.measure_steps) as f64;
        assert!((p.particle_steps - p.fill_particle_steps - dense).abs() < 1e-6 * dense);
    }

    /// A narrow domain under the paper's full force is warned about, with
    /// the force that gives the paper's pressure; the scaled force of the
    /// demo, and a 2D box at half the width (2 ×), are not.
    #[test]
    fn a_narrow_domain_under_the_papers_force_is_warned_with_the_scaled_force() {
        let pressure_warnings = |domain: Domain, w: f64, force: f64| -> Vec<String> {
            let mut spec = RunSpec::paper(domain, 0.754, 1);
            spec.width_over_length = Some(w);
            spec.target_force = force;
            plan(&spec, 1)
                .unwrap()
                .warnings
                .into_iter()
                .filter(|w| w.contains("presses"))
                .collect()
        };
        let narrow = pressure_warnings(Domain::ThreeD, 5.0, 500.0);
        assert_eq!(narrow.len(), 1, "{narrow:?}");
        assert!(narrow[0].contains("4.0 ×"), "{}", narrow[0]);
        assert!(narrow[0].contains("target_force = 125 N"), "{}", narrow[0]);
        assert!(pressure_warnings(Domain::ThreeD, 5.0, 125.0).is_empty());
        assert!(pressure_warnings(Domain::ThreeD, 10.0, 500.0).is_empty());
        assert!(pressure_warnings(Domain::TwoD, 15.0, 500.0).is_empty());
        let pseudo = pressure_warnings(Domain::Pseudo2dT2, 10.0, 500.0);
        assert!(
            pseudo.len() == 1 && pseudo[0].contains("3.0 ×"),
            "{pseudo:?}"
        );
    }

    /// Held, the drop moves fewer particles for as many steps, and the
    /// released 2D bed settles longer.
    #[test]
    fn a_held_drop_moves_fewer_particles_and_settles_longer() {
        let free = plan(&drop_spec(Domain::TwoD, 0.754), 1).unwrap();
        let mut held_spec = drop_spec(Domain::TwoD, 0.754);
        held_spec.freeze_depth = Some(3.0);
        let held = plan(&held_spec, 1).unwrap();
        assert_eq!(held.fill_steps, free.fill_steps);
        assert!(held.fill_particle_steps < 0.6 * free.fill_particle_steps);
        assert!(held.fill_free_batches.is_finite());
        assert!(held.settle_steps > free.settle_steps);
    }

    /// The lattice's top layer falls onto the bed, then the bed comes to
    /// rest; the paper's rule waits its three fall times.
    #[test]
    fn the_lattice_settles_after_its_fall() {
        let mut spec = drop_spec(Domain::ThreeD, 0.86);
        spec.fill = Fill::Lattice;
        let p = plan(&spec, 1).unwrap();
        let h = p.fill_height_m;
        let v = (2.0 * GRAVITY * h).sqrt();
        assert!((p.impact_speed_m_s - v).abs() < 1e-12);
        let dt = spec.time_step();
        let settle = p.settle_steps as f64 * dt;
        let fall_of_all = (2.0 * h / GRAVITY).sqrt();
        let rest = REST_AFTER_IMPACT * v / GRAVITY;
        assert!(settle < fall_of_all + rest + dt && settle > 0.9 * fall_of_all + rest);
        assert_eq!(p.fill_steps, 0);
        assert_eq!(p.fill_particle_steps, 0.0);
        spec.settle = SettleRule::Paper;
        let paper = plan(&spec, 1).unwrap();
        assert_eq!(paper.settle_steps, (3.0 * fall_of_all / dt).ceil() as u64);
    }

    /// The dense bed's packing fraction runs through the measured points.
    #[test]
    fn the_dense_bed_runs_through_its_measurements() {
        let star = |psi, w| dense_bed_packing_fraction(Domain::ThreeD, ShapeKind::Star, psi, w);
        assert!((star(0.53, 6.0) - 0.293).abs() < 1e-12);
        assert!((star(0.86, 6.0) - 0.579).abs() < 1e-12);
        assert!((star(0.616, 6.0) - 0.5 * (0.293 + 0.468)).abs() < 1e-9);
        assert!((star(0.619, 10.0) - 0.427).abs() < 1e-12);
        assert!((star(0.702, 10.0) - 0.497).abs() < 1e-12);
        // Between the two diameters, linear in L / D: D = 7.5 L is halfway.
        assert!((star(0.53, 7.5) - 0.5 * (0.293 + 0.329)).abs() < 1e-12);
        // Outside the two measured diameters, the nearer table.
        assert_eq!(star(0.702, 30.0), star(0.702, 10.0));
        assert_eq!(star(0.702, 5.0), star(0.702, 6.0));
        assert!(star(0.3, 5.0) >= 0.05 && star(1.0, 30.0) <= 0.64);
        let cross = |psi| dense_bed_packing_fraction(Domain::TwoD, ShapeKind::Cross, psi, 15.0);
        assert!((cross(0.585) - 0.594).abs() < 1e-12);
        assert!((cross(0.754) - 0.771).abs() < 1e-12);
        assert_eq!(cross(1.0), 0.84);
    }

    /// A recorded run (the free drop, 3D stars Ψ = 0.53, N = 700,
    /// docs/results/equivalence/): the plan of its own spec comes within
    /// the model's stated errors of what it took.
    #[test]
    fn the_plan_of_a_recorded_drop_comes_near_it() {
        let text = include_str!("../../tests/snapshots/result-drop-3d-star.json");
        let r = RunResult::from_json(text).unwrap();
        let p = plan(&r.spec, 1).unwrap();
        assert_eq!(p.n, r.n_particles as u64);
        let fill = p.fill_steps as f64 / r.phase_steps.fill as f64;
        assert!((fill - 1.0).abs() < 0.05, "fill steps {fill}");
        let n = r.n_particles as f64;
        let fill_ps = r.particle_steps as f64 - n * (r.steps - r.phase_steps.fill) as f64;
        let ratio = p.fill_particle_steps / fill_ps;
        assert!((ratio - 1.0).abs() < 0.05, "fill particle-steps {ratio}");
        let total = p.particle_steps / r.particle_steps as f64;
        assert!((total - 1.0).abs() < 0.25, "particle-steps {total}");
    }
}
