//! Packing runs end to end (docs/spec.md §4–5) at tiny sizes: every domain
//! completes, holds its particles, balances its forces, reproduces itself
//! bit for bit and resumes from checkpoints bit-identically.

use std::sync::atomic::AtomicBool;

use granular_physics::dem::checkpoint::{read_checkpoint, spec_hash, write_checkpoint};
use granular_physics::run::execute::{RunOptions, RunOutcome, execute, final_state_hash};
use granular_physics::run::protocol::{MeasureState, PackingRun, Phase, RunCheckpoint};
use granular_physics::run::spec::{
    Compression, Domain, Fill, Measure, ParticleCount, RunSpec, SettleRule, TimeStep,
    WALL_OVERLAP_SLOW, WALL_OVERLAP_STOP,
};

/// A tiny run of the paper's literal protocol (lattice, first reach): 16
/// particles of Ψ = 0.75 in a domain 3 L wide, settled by the early-stop
/// rule, compressed to 10 N. dt = 5e-6 s is below t_col/20 (7.6e-6 s for
/// the lightest pair of these crosses/stars).
fn tiny(domain: Domain, seed: u64) -> RunSpec {
    let mut spec = RunSpec::paper_literal(domain, 0.75, seed);
    spec.n = ParticleCount::Count(16);
    spec.width_over_length = Some(3.0);
    spec.target_force = 10.0;
    spec.dt = TimeStep::Seconds(5e-6);
    spec.settle = SettleRule::EarlyStop;
    spec.settle_tolerance = Some(1e-8);
    spec
}

/// A tiny run of the defaults but poured (batches just above the bed):
/// dt = auto, settled to rest, measured at equilibrium; 40 particles in a
/// domain 3 L wide.
fn tiny_poured(domain: Domain, seed: u64) -> RunSpec {
    let mut spec = RunSpec::paper(domain, 0.75, seed);
    spec.fill = Fill::Pour;
    spec.n = ParticleCount::Count(40);
    spec.width_over_length = Some(3.0);
    spec.target_force = 5.0;
    spec
}

fn inside(run: &PackingRun) -> bool {
    let b = run.sim.settings.bounds.expect("runs have bounds");
    run.sim
        .bodies
        .iter()
        .all(|p| (0..3).all(|k| p.position[k] >= b.min[k] && p.position[k] <= b.max[k]))
}

#[test]
fn every_domain_completes_with_the_target_force() {
    for domain in Domain::ALL {
        let mut run = PackingRun::new(&tiny(domain, 1), 2).unwrap();
        run.run_to_end().unwrap();
        assert_eq!(run.state.phase, Phase::Done);
        assert!(
            run.top_wall_force() >= 10.0,
            "{domain}: {}",
            run.top_wall_force()
        );
        assert!(inside(&run), "{domain}: a particle left the domain");
        if domain == Domain::TwoD {
            for b in &run.sim.bodies {
                assert_eq!(b.position.z, 0.0);
                assert_eq!(b.velocity.z, 0.0);
                assert_eq!((b.angular_momentum.x, b.angular_momentum.y), (0.0, 0.0));
                assert_eq!((b.orientation.i, b.orientation.j), (0.0, 0.0));
            }
        }
    }
}

#[test]
fn held_packing_balances_its_weight() {
    // At rest, with frictionless side walls (horizontal normals), vertical
    // momentum balance gives: bottom force = top force + total weight. The
    // hold must last until the packing is at rest: these 16-particle
    // packings rearrange after the wall stops (the 3D one relaxes off the
    // top wall entirely, leaving bottom = weight), and 0.02–0.1 s was
    // measured to be too short for that (kinetic energy 9e-6 and 1e-6 J;
    // 2e-14 J after 0.3 s).
    for domain in [Domain::TwoD, Domain::ThreeD] {
        let mut spec = tiny(domain, 2);
        spec.hold_time = 0.3;
        let mut run = PackingRun::new(&spec, 2).unwrap();
        run.run_to_end().unwrap();
        let weight: f64 = run.sim.properties.iter().map(|p| p.mass * 9.81).sum();
        let (top, bottom) = (run.top_wall_force(), run.bottom_wall_force());
        let balance = (bottom - (top + weight)).abs() / bottom;
        assert!(
            balance < 0.02,
            "{domain}: bottom {bottom} vs top {top} + weight {weight}"
        );
    }
}

#[test]
fn same_seed_same_hash_on_one_and_two_threads() {
    let spec = tiny(Domain::ThreeD, 3);
    let hash = |threads| {
        let mut run = PackingRun::new(&spec, threads).unwrap();
        run.run_to_end().unwrap();
        final_state_hash(&run)
    };
    let one = hash(1);
    assert_eq!(one, hash(2));
    let mut other = PackingRun::new(&tiny(Domain::ThreeD, 4), 2).unwrap();
    other.run_to_end().unwrap();
    assert_ne!(one, final_state_hash(&other));
}

#[test]
fn resumed_runs_end_bit_identical() {
    let spec = tiny(Domain::Pseudo2dT1, 5);
    let mut reference = PackingRun::new(&spec, 2).unwrap();
    reference.run_to_end().unwrap();
    let expected = final_state_hash(&reference);
    let compress_start = reference.state.compress_start.unwrap();
    // Interrupt at the very start, mid-settle, right at and after the start
    // of compression.
    let stops = [1, compress_start / 2, compress_start, compress_start + 300];
    assert_resumes_to(&spec, &stops, &expected);
}

/// Interrupted after each of `stops` steps on 2 threads, checkpointed and
/// resumed on 1, the run ends with the final state hash `expected`.
fn assert_resumes_to(spec: &RunSpec, stops: &[u64], expected: &str) {
    let dir = tempdir();
    let path = dir.join("ckpt.bin");
    let hash = spec_hash(&spec.canonical_json());
    for &stop in stops {
        let mut run = PackingRun::new(spec, 2).unwrap();
        run.advance(stop).unwrap();
        write_checkpoint(&path, &hash, &run.checkpoint(0.0)).unwrap();
        drop(run);
        let checkpoint: RunCheckpoint = read_checkpoint(&path, &hash).unwrap();
        let mut resumed = PackingRun::resume(spec, checkpoint, 1).unwrap();
        resumed.run_to_end().unwrap();
        assert_eq!(
            final_state_hash(&resumed),
            expected,
            "interrupted at step {stop}"
        );
    }
}

fn tempdir() -> std::path::PathBuf {
    let dir = std::env::temp_dir().join(format!(
        "gc-run-{}-{}",
        std::process::id(),
        std::time::SystemTime::now()
            .duration_since(std::time::UNIX_EPOCH)
            .unwrap()
            .as_nanos()
    ));
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

fn refusal(spec: &RunSpec) -> String {
    let err = PackingRun::new(spec, 1).err().expect("refused");
    err.to_string()
}

#[test]
fn impossible_specs_are_refused_with_numbers() {
    let mut s = tiny(Domain::ThreeD, 1);
    s.dt = TimeStep::Seconds(1e-4);
    let msg = refusal(&s);
    assert!(msg.contains("dt = 1.000e-4 s exceeds t_col/20"), "{msg}");
    let mut s = tiny(Domain::TwoD, 1);
    s.psi = 1.3;
    assert!(refusal(&s).contains("choose Ψ in ["), "{}", refusal(&s));
    let mut s = tiny(Domain::TwoD, 1);
    s.width_over_length = Some(0.9);
    let msg = refusal(&s);
    assert!(msg.contains("not wider than the largest particle"), "{msg}");
    let mut s = tiny(Domain::TwoD, 1);
    s.target_force = 0.0;
    assert!(
        refusal(&s).contains("target_force = 0 N must be positive"),
        "{}",
        refusal(&s)
    );
    let mut s = tiny(Domain::TwoD, 1);
    s.compression_speed = -1.0;
    assert!(refusal(&s).contains("compression_speed = -1 m/s must be positive"));
    let n_zero =
        toml::from_str::<RunSpec>("domain = \"2d\"\npsi = 0.7\nseed = 1\nn = 0\n").unwrap_err();
    assert!(n_zero.to_string().contains("must be positive"), "{n_zero}");
    let mut s = tiny(Domain::TwoD, 1);
    s.shape = Some(granular_physics::geometry::ShapeKind::Star);
    assert!(refusal(&s).contains("planar"), "{}", refusal(&s));
}

#[test]
fn execute_writes_the_files_and_refuses_foreign_or_broken_checkpoints() {
    let dir = tempdir();
    let spec = tiny(Domain::TwoD, 6);
    let mut options = RunOptions::new(dir.join("run"));
    options.progress_bar = false;
    let never = AtomicBool::new(false);
    let RunOutcome::Completed(result) = execute(&spec, &options, &never).unwrap() else {
        panic!("not interrupted");
    };
    for file in [
        "result.json",
        "packing.json",
        "packing.vtu",
        "contacts.vtp",
        "contacts.csv",
    ] {
        assert!(options.out_dir.join(file).exists(), "{file} missing");
    }
    assert_eq!(result.n_particles, 16);
    assert!(result.top_wall_force_n >= 10.0);
    // The step's stages are timed (issue 13): inside the attempt's wall
    // time, and what result.json says is what execute returned.
    let stages = result.stage_seconds.expect("stage_seconds");
    assert!(
        stages.contacts > 0.0 && stages.gather > 0.0 && stages.integration > 0.0,
        "{stages:?}"
    );
    assert!(stages.total() <= result.wall_time_s, "{stages:?}");
    let written: serde_json::Value = serde_json::from_str(
        &std::fs::read_to_string(options.out_dir.join("result.json")).unwrap(),
    )
    .unwrap();
    assert_eq!(
        written["stage_seconds"]["contacts"].as_f64(),
        Some(stages.contacts)
    );
    assert!(
        !options.checkpoint_path().exists(),
        "a finished run removes its checkpoint"
    );

    // A checkpoint of another spec is refused and left alone.
    let path = options.checkpoint_path();
    let other = tiny(Domain::TwoD, 7);
    let run = PackingRun::new(&other, 1).unwrap();
    write_checkpoint(
        &path,
        &spec_hash(&other.canonical_json()),
        &run.checkpoint(0.0),
    )
    .unwrap();
    let err = execute(&spec, &options, &never).unwrap_err().to_string();
    assert!(
        err.contains("belongs to another run spec") && err.contains("--fresh"),
        "{err}"
    );
    assert!(path.exists());
    // A corrupt one too.
    let mut bytes = std::fs::read(&path).unwrap();
    let middle = bytes.len() / 2;
    bytes[middle] ^= 0xff;
    std::fs::write(&path, &bytes).unwrap();
    let err = execute(&spec, &options, &never).unwrap_err().to_string();
    assert!(err.contains("corrupt"), "{err}");
    // Another format version.
    bytes[middle] ^= 0xff;
    bytes[8] = 99;
    std::fs::write(&path, &bytes).unwrap();
    let err = execute(&spec, &options, &never).unwrap_err().to_string();
    assert!(err.contains("format version 99"), "{err}");
    // --fresh starts over and gives the same packing as the first run.
    options.fresh = true;
    let RunOutcome::Completed(again) = execute(&spec, &options, &never).unwrap() else {
        panic!("not interrupted");
    };
    assert_eq!(again.final_state_hash, result.final_state_hash);
}

/// `final_state_hash` of the tiny literal runs (lattice, first reach, a
/// hold of 0.01 s, seed 9, n = 16, W = 3 L, 5 N, dt = 5e-6 s, early stop at
/// 1e-8 m) as the version before the pour fill (commit 1988239) computed
/// them: the new protocol code leaves the literal protocol bit-identical.
#[test]
fn the_literal_protocol_reproduces_the_previous_version_bit_for_bit() {
    let expected = [
        (Domain::TwoD, "dad58a0d675094f7"),
        (Domain::ThreeD, "80931baba98c7623"),
        (Domain::Pseudo2dT1, "def157cfdbb85e0c"),
    ];
    for (domain, prefix) in expected {
        let mut spec = tiny(domain, 9);
        spec.target_force = 5.0;
        spec.hold_time = 0.01;
        let mut run = PackingRun::new(&spec, 2).unwrap();
        run.run_to_end().unwrap();
        let hash = final_state_hash(&run);
        assert!(hash.starts_with(prefix), "{domain}: {hash}");
    }
}

/// Every domain, poured with dt = auto: the run completes, no particle
/// lands faster than the design bound (3 m/s), the measurement is at
/// equilibrium, and at equilibrium the vertical force balance of a static
/// packing between frictionless walls holds: bottom = top + weight (2 %),
/// |F_top − target| ≤ 1 % of the target.
#[test]
fn poured_runs_land_gently_and_end_in_equilibrium() {
    for domain in Domain::ALL {
        let spec = tiny_poured(domain, 9);
        let mut run = PackingRun::new(&spec, 2).unwrap();
        run.run_to_end().unwrap();
        let s = &run.state;
        assert_eq!(run.sim.len(), 40, "{domain}");
        assert!(s.pour.as_ref().unwrap().batches >= 1);
        assert!(
            s.impact.max_speed > 0.0 && s.impact.max_speed <= 3.0,
            "{domain}: impact {} m/s",
            s.impact.max_speed
        );
        assert!(
            s.impact.untouched.is_empty(),
            "{domain}: particles never landed"
        );
        assert_eq!(s.measure_state, Some(MeasureState::Equilibrium), "{domain}");
        assert!(s.unbalanced_force_ratio.unwrap() < 0.01);
        let (top, bottom, weight) = (run.top_wall_force(), run.bottom_wall_force(), run.weight());
        assert!((top - 5.0).abs() <= 0.05, "{domain}: top {top} N");
        let balance = (bottom - (top + weight)).abs() / bottom;
        assert!(
            balance < 0.02,
            "{domain}: bottom {bottom} vs top {top} + weight {weight}"
        );
        assert!(inside(&run), "{domain}: a particle left the domain");
        let dt = spec.time_step();
        let limit = spec.largest_time_step(&spec.template().unwrap());
        assert!((dt - 0.8 * limit).abs() < 1e-15 * limit, "{dt} vs {limit}");
    }
}

/// `n = "auto"` with the default fill (the drop): batches are dropped
/// until the bed reaches the height rule, and the compressed packing is at
/// least twice as high as the domain is wide (a small 2D box of 3 L keeps
/// this quick).
#[test]
fn auto_n_fills_until_the_height_rule_holds() {
    let mut spec = RunSpec::paper(Domain::TwoD, 0.75, 4);
    spec.width_over_length = Some(3.0);
    spec.target_force = 5.0;
    let mut run = PackingRun::new(&spec, 2).unwrap();
    run.run_to_end().unwrap();
    let height_over_width = run.top_wall_height() / run.geometry.width;
    assert!(
        height_over_width >= 2.0,
        "height {height_over_width} widths with {} particles",
        run.sim.len()
    );
    let target = run.state.pour.as_ref().unwrap().height_target.unwrap();
    assert!((target / run.geometry.width - 2.16).abs() < 1e-9);
}

/// The pour adds particles during the run: a checkpoint taken in the fill
/// (after some batches), while settling, in the compression and in the
/// equilibrium servo resumes bit-identically, on another thread count.
#[test]
fn poured_runs_resume_bit_identically_in_every_phase() {
    let spec = tiny_poured(Domain::Pseudo2dT1, 5);
    let mut reference = PackingRun::new(&spec, 2).unwrap();
    let mut stops = Vec::new();
    let mut last = Phase::Fill;
    let mut batches = 1;
    while reference.state.phase != Phase::Done {
        reference.advance(1).unwrap();
        let batches_now = reference.state.pour.as_ref().unwrap().batches;
        if reference.state.phase != last || batches_now != batches {
            // 7 steps into each new phase or batch.
            stops.push(reference.sim.step + 7);
            last = reference.state.phase;
            batches = batches_now;
        }
    }
    let expected = final_state_hash(&reference);
    assert!(stops.len() >= 4, "phases and batches seen: {stops:?}");
    assert_resumes_to(&spec, &stops, &expected);
}

/// `compression = "limited"`: in the compression the top wall moves at the
/// compression speed times `clamp((0.4 − δ)/(0.4 − 0.1), 0, 1)`, `δ` its
/// largest contact overlap over d; a load of 150 N on 40 crosses makes it
/// slow down. With `"constant"` (the literal protocol) it keeps the
/// compression speed.
#[test]
fn the_top_wall_slows_while_one_of_its_contacts_overlaps_much() {
    for compression in [Compression::Limited, Compression::Constant] {
        let mut spec = tiny_poured(Domain::TwoD, 3);
        spec.target_force = 150.0;
        spec.compression = compression;
        // One thread: the second core runs the other tests meanwhile.
        let mut run = PackingRun::new(&spec, 1).unwrap();
        let mut slowed = 0;
        while run.state.phase != Phase::Done {
            run.advance(1).unwrap();
            if run.state.phase != Phase::Compress || run.state.compress_start == Some(run.sim.step)
            {
                continue;
            }
            let overlap = run.sim.largest_wall_overlap(1);
            let factor = match compression {
                Compression::Limited => ((WALL_OVERLAP_STOP - overlap)
                    / (WALL_OVERLAP_STOP - WALL_OVERLAP_SLOW))
                    .clamp(0.0, 1.0),
                Compression::Constant => 1.0,
            };
            assert_eq!(run.top_wall_speed(), 0.25 * factor, "overlap {overlap}");
            slowed += usize::from(factor < 1.0);
        }
        match compression {
            Compression::Limited => {
                // The equilibrium servo is slowed too.
                assert!(slowed > 0);
                assert!(run.state.wall_slowed_steps as usize >= slowed);
            }
            Compression::Constant => assert_eq!(run.state.wall_slowed_steps, 0),
        }
    }
}

/// Freezing the deep bed during the pour: with a freeze depth of half a
/// particle length, particles deep in the bed are held fixed (they keep
/// their pose exactly) while later batches land, all are free again when
/// settling starts, and checkpoints taken while some are held resume
/// bit-identically on another thread count.
#[test]
fn the_deep_bed_is_held_during_the_pour_and_released_for_settling() {
    let mut spec = tiny_poured(Domain::TwoD, 6);
    spec.n = ParticleCount::Count(120);
    spec.freeze_depth = Some(0.5);
    // One thread: the second core runs the other tests meanwhile.
    let mut run = PackingRun::new(&spec, 1).unwrap();
    let mut held_poses = std::collections::BTreeMap::new();
    let mut stops = Vec::new();
    while run.state.phase == Phase::Fill {
        run.advance(1).unwrap();
        let Some(pour) = &run.state.pour else { break };
        for &p in &pour.frozen {
            let b = &run.sim.bodies[p as usize];
            let pose = (b.position, b.orientation);
            let first = *held_poses.entry(p).or_insert(pose);
            assert_eq!(first, pose, "held particle {p} moved");
            assert!(run.sim.properties[p as usize].fixed);
        }
        if pour.frozen.len() > stops.len() * 10 && stops.len() < 3 {
            stops.push(run.sim.step + 3);
        }
    }
    assert!(
        held_poses.len() >= 10,
        "{} particles held",
        held_poses.len()
    );
    assert!(run.state.pour.as_ref().unwrap().frozen.is_empty());
    assert!(run.sim.properties.iter().all(|p| !p.fixed));
    run.run_to_end().unwrap();
    assert_eq!(run.state.measure_state, Some(MeasureState::Equilibrium));
    assert!(stops.len() >= 2, "checkpoints while held: {stops:?}");
    assert_resumes_to(&spec, &stops, &final_state_hash(&run));
}

#[test]
fn spec_defaults_are_the_new_protocol_and_literal_is_the_papers() {
    let spec = RunSpec::paper(Domain::ThreeD, 0.53, 1);
    assert_eq!(
        (spec.fill, spec.measure, spec.dt, spec.settle),
        (
            Fill::Drop,
            Measure::Equilibrium,
            TimeStep::Auto,
            SettleRule::Rest
        )
    );
    assert_eq!(
        (spec.compression, spec.freeze_depth(), spec.drop_speed()),
        (Compression::Limited, 0.0, Some(4.0))
    );
    let literal = RunSpec::paper_literal(Domain::ThreeD, 0.53, 1);
    assert_eq!(
        (literal.fill, literal.measure, literal.dt, literal.settle),
        (
            Fill::Lattice,
            Measure::FirstReach,
            TimeStep::Seconds(2e-6),
            SettleRule::Paper
        )
    );
    assert_eq!(literal.compression, Compression::Constant);
    let mut held = spec.clone();
    held.hold_time = 0.1;
    assert!(refusal(&held).contains("first-reach"), "{}", refusal(&held));
}

/// The drop fill: batches as dilute as the paper's lattice, each particle
/// thrown down to reach the bed at the drop speed (2 m/s here). Every
/// particle lands, the largest speed at a first contact is the drop speed
/// plus at most the drawn 0.25 m/s and what the fall within a batch adds,
/// the run ends in equilibrium, and it resumes bit-identically from the
/// fill, the settling and the compression.
#[test]
fn dropped_runs_land_at_the_drop_speed_and_resume_bit_identically() {
    let mut spec = tiny_poured(Domain::ThreeD, 3);
    spec.fill = Fill::Drop;
    spec.drop_speed_m_s = Some(2.0);
    let mut reference = PackingRun::new(&spec, 1).unwrap();
    let mut stops = Vec::new();
    let mut last = Phase::Fill;
    while reference.state.phase != Phase::Done {
        reference.advance(1).unwrap();
        if reference.state.phase != last {
            stops.push(reference.sim.step + 7);
            last = reference.state.phase;
        }
    }
    let s = &reference.state;
    assert!(s.impact.untouched.is_empty(), "particles never landed");
    assert!(
        s.impact.max_speed > 1.5 && s.impact.max_speed < 2.0 + 0.25 + 0.5,
        "largest impact {} m/s",
        s.impact.max_speed
    );
    // Dilute batches: more of them than the 40 particles' one or two pours.
    assert!(s.pour.as_ref().unwrap().batches >= 3);
    assert_eq!(s.measure_state, Some(MeasureState::Equilibrium));
    let expected = final_state_hash(&reference);
    assert_resumes_to(&spec, &stops, &expected);
}

/// The height rule on the case that broke it: 3D, D = 6 L, Ψ = 0.702,
/// 180 N, seed 2, the pour and n = "auto". Its pour used to end after one
/// batch with N = 421 (the first batch touched itself in mid-air at rest,
/// and its highest point was above the target), and the compressed packing
/// was 1.04 widths high. It must now be at least two widths high.
#[test]
fn the_height_rule_holds_where_one_batch_used_to_end_the_pour() {
    let mut spec = RunSpec::paper(Domain::ThreeD, 0.702, 2);
    spec.fill = Fill::Pour;
    spec.width_over_length = Some(6.0);
    spec.target_force = 180.0;
    spec.compression_speed = 0.1;
    // One thread: the same bits as on two (the determinism tests), and the
    // second core runs the other tests meanwhile (a whole run gains only
    // 4-12 % from a second thread).
    let mut run = PackingRun::new(&spec, 1).unwrap();
    run.run_to_end().unwrap();
    let height_over_width = run.top_wall_height() / run.geometry.width;
    let pour = run.state.pour.as_ref().unwrap();
    assert!(
        height_over_width >= 2.0,
        "{height_over_width} widths with {} particles in {} batches ({} top-ups)",
        run.sim.len(),
        pour.batches,
        pour.top_ups
    );
    assert!(pour.batches >= 2, "{} batches", pour.batches);
}
