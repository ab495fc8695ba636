//! `campaign run` (one packing run from a spec file and flags) and
//! `campaign analyze` (its analysis redone from its files).

use std::io::Write;
use std::path::PathBuf;
use std::process::ExitCode;

use anyhow::{Context, Result};
use clap::Args;

use super::{quiet, usage};
use crate::geometry::ShapeKind;
use crate::run::execute::{
    ReanalysisError, RunError, RunOptions, RunOutcome, execute, interrupt_flag, reanalyze,
};
use crate::run::spec::{
    Compression, Domain, Fill, Measure, ParticleCount, RunSpec, SettleRule, TimeStep,
};

use crate::run::execute::EXIT_INTERRUPTED;

#[derive(Debug, Args)]
pub(super) struct RunArgs {
    /// Run spec (TOML); flags given as well override its fields (default:
    /// none, the paper's spec for --domain and --psi).
    #[arg(long)]
    spec: Option<PathBuf>,
    /// 2d, pseudo2d-T1, pseudo2d-T2 or 3d (required without --spec).
    #[arg(long)]
    domain: Option<Domain>,
    /// sphere, cross or star (default: cross in 2d, star elsewhere).
    #[arg(long)]
    shape: Option<ShapeKind>,
    /// Sphericity Ψ (required without --spec, except for --shape sphere,
    /// whose Ψ is 1).
    #[arg(long, allow_negative_numbers = true)]
    psi: Option<f64>,
    /// Random seed of the particle sizes, positions and orientations
    /// (default: 1).
    #[arg(long)]
    seed: Option<u64>,
    /// Number of particles, or "auto" (default: auto; with the drop or pour
    /// fill, fill until the compressed packing is twice as high as wide).
    #[arg(long)]
    n: Option<ParticleCount>,
    /// Box width or cylinder diameter over the nominal length L (default:
    /// 30, 10 in 3d).
    #[arg(long, allow_negative_numbers = true)]
    width_over_length: Option<f64>,
    /// Size-factor half-width p (default: the table of docs/spec.md §2,
    /// by domain, shape and Ψ).
    #[arg(long, allow_negative_numbers = true)]
    polydispersity: Option<f64>,
    /// Force on the top wall that ends the compression [N] (default: 500).
    #[arg(long, allow_negative_numbers = true)]
    target_force: Option<f64>,
    /// Top-wall speed [m/s] (default: 0.25).
    #[arg(long, allow_negative_numbers = true)]
    compression_speed: Option<f64>,
    /// Pour and drop fills: hold particles deeper than this many largest
    /// particle lengths below the bed top fixed while later batches land
    /// (0: keep every particle free) (default: 3 for the pour, 0 for the
    /// drop).
    #[arg(long, allow_negative_numbers = true)]
    freeze_depth: Option<f64>,
    /// How the top wall moves: limited (at the compression speed, slowed
    /// while one of its contacts overlaps by more than 0.1 d and stopped at
    /// 0.4 d until the packing rearranges) or constant (the paper's literal
    /// constant speed) (default: limited).
    #[arg(long)]
    compression: Option<Compression>,
    /// Time to hold the wall after reaching the target [s], with --measure
    /// first-reach only (default: 0).
    #[arg(long, allow_negative_numbers = true)]
    hold_time: Option<f64>,
    /// How settling ends: rest (at rest, at the latest after the paper's
    /// time), paper (the paper's time 3 sqrt(2h/g)) or early-stop (mean
    /// displacement per step below --settle-tolerance) (default: rest).
    #[arg(long)]
    settle: Option<SettleRule>,
    /// Early-stop tolerance: mean displacement per step [m] (default:
    /// 0.01 sqrt(g d) dt, a bed at rest).
    #[arg(long)]
    settle_tolerance: Option<f64>,
    /// Time step [s], or "auto" (default: auto, 0.8 t_col/20 of the
    /// lightest pair).
    #[arg(long, allow_negative_numbers = true)]
    dt: Option<TimeStep>,
    /// How the domain is filled: pour (batches just above the bed, landing
    /// at ≤ 2.5 m/s), drop (dilute batches as dense as the paper's lattice,
    /// each particle thrown down to reach the bed at --drop-speed) or
    /// lattice (the paper's single lattice) (default: drop).
    #[arg(long)]
    fill: Option<Fill>,
    /// Drop fill: the speed at which each particle reaches the bed [m/s]
    /// (default: 4).
    #[arg(long)]
    drop_speed: Option<f64>,
    /// When the packing is measured: equilibrium (static under the load,
    /// the top wall force-controlled) or first-reach (the first step with
    /// the target force, the paper's literal instant) (default:
    /// equilibrium).
    #[arg(long)]
    measure: Option<Measure>,
    /// Longest servo-controlled relaxation of the equilibrium measurement
    /// [s] (default: 0.5).
    #[arg(long, allow_negative_numbers = true)]
    equilibrium_cap: Option<f64>,
    /// Particle density [kg/m³] (default: 1000).
    #[arg(long, allow_negative_numbers = true)]
    density: Option<f64>,
    /// Normal stiffness kn [N/m] (default: 1e5).
    #[arg(long, allow_negative_numbers = true)]
    kn: Option<f64>,
    /// Tangential stiffness kt [N/m] (default: 5e4).
    #[arg(long, allow_negative_numbers = true)]
    kt: Option<f64>,
    /// Normal damping factor ηn (default: 0.2).
    #[arg(long, allow_negative_numbers = true)]
    eta_n: Option<f64>,
    /// Tangential damping factor ηt (default: 0.2).
    #[arg(long, allow_negative_numbers = true)]
    eta_t: Option<f64>,
    /// Friction coefficient μ (default: 0.5).
    #[arg(long, allow_negative_numbers = true)]
    mu: Option<f64>,
    /// Element diameter d [m] (default: 0.005).
    #[arg(long, allow_negative_numbers = true)]
    diameter: Option<f64>,
    /// Output directory.
    #[arg(long)]
    out: PathBuf,
    /// Threads of the simulation.
    #[arg(long, default_value_t = 2)]
    threads: usize,
    /// Checkpoint file (default OUT/checkpoint.bin); an existing one is resumed.
    #[arg(long)]
    checkpoint: Option<PathBuf>,
    /// Wall time between checkpoints [s].
    #[arg(long, default_value_t = 300.0)]
    checkpoint_every: f64,
    /// Ignore an existing checkpoint and start over.
    #[arg(long)]
    fresh: bool,
    /// Also write the packing every SECONDS of simulated time into
    /// OUT/series/ and list the frames (and the final packing) in
    /// OUT/packing.pvd, for ParaView (default: no series).
    #[arg(long, value_name = "SECONDS")]
    dump_every: Option<f64>,
    /// Checkpoint and stop when the parent process dies (used by workers).
    #[arg(long, hide = true)]
    exit_with_parent: bool,
}

#[derive(Debug, Args)]
pub(super) struct AnalyzeArgs {
    /// Output directory of a finished `campaign run`.
    dir: PathBuf,
}

/// The run spec of `campaign run`: the spec file if any, then the flags.
fn run_spec(args: &RunArgs) -> Result<RunSpec> {
    let mut spec = match &args.spec {
        Some(path) => {
            let text = std::fs::read_to_string(path)
                .map_err(|e| usage(format!("cannot read run spec {}: {e}", path.display())))?;
            toml::from_str::<RunSpec>(&text)
                .map_err(|e| usage(format!("{}: {e}", path.display())))?
        }
        None => {
            let domain = args
                .domain
                .ok_or_else(|| usage("give --domain (or --spec FILE)"))?;
            let psi = match (args.psi, args.shape) {
                (Some(psi), _) => psi,
                (None, Some(ShapeKind::Sphere)) => 1.0,
                (None, _) => return Err(usage("give --psi (or --spec FILE)")),
            };
            RunSpec::paper(domain, psi, args.seed.unwrap_or(1))
        }
    };
    macro_rules! set {
        ($($field:ident => $target:expr),* $(,)?) => {
            $(if let Some(v) = args.$field { $target = v; })*
        };
    }
    set!(domain => spec.domain, psi => spec.psi, seed => spec.seed, n => spec.n,
         target_force => spec.target_force, compression_speed => spec.compression_speed,
         compression => spec.compression,
         hold_time => spec.hold_time, settle => spec.settle, dt => spec.dt, fill => spec.fill,
         measure => spec.measure, equilibrium_cap => spec.equilibrium_cap, density => spec.material.density, kn => spec.material.kn, kt => spec.material.kt,
         eta_n => spec.material.eta_n, eta_t => spec.material.eta_t, mu => spec.material.mu,
         diameter => spec.material.diameter);
    if args.shape.is_some() {
        spec.shape = args.shape;
    }
    if args.freeze_depth.is_some() {
        spec.freeze_depth = args.freeze_depth;
    }
    if args.drop_speed.is_some() {
        spec.drop_speed_m_s = args.drop_speed;
    }
    if args.settle_tolerance.is_some() {
        spec.settle_tolerance = args.settle_tolerance;
    }
    if args.width_over_length.is_some() {
        spec.width_over_length = args.width_over_length;
    }
    if args.polydispersity.is_some() {
        spec.polydispersity = args.polydispersity;
    }
    Ok(spec)
}

pub(super) fn run(args: RunArgs) -> Result<ExitCode> {
    // First of all, so that a SIGTERM from a worker that stops right after
    // starting this run checkpoints it instead of killing it (which would
    // count as a failed attempt).
    let interrupt = interrupt_flag().context("cannot install the SIGINT/SIGTERM handler")?;
    crate::campaign::guard::check_threads("--threads", args.threads).map_err(usage)?;
    if !(args.checkpoint_every.is_finite() && args.checkpoint_every > 0.0) {
        return Err(usage(
            "--checkpoint-every must be a positive number of seconds",
        ));
    }
    if let Some(every) = args.dump_every {
        crate::run::series::FrameSeries::new(every, 0.0).map_err(usage)?;
    }
    let spec = run_spec(&args)?;
    // Too large to allocate: refused with the numbers (issue 17 (3)).
    if spec.problems().is_empty() {
        let size = crate::campaign::guard::run_size_problems(&spec, true);
        if !size.is_empty() {
            return Err(usage(format!("run refused: {}", size.join("; "))));
        }
    }
    let options = RunOptions {
        threads: args.threads,
        checkpoint: args.checkpoint.clone(),
        checkpoint_every: std::time::Duration::from_secs_f64(args.checkpoint_every),
        fresh: args.fresh,
        parent_pid: args
            .exit_with_parent
            .then(std::os::unix::process::parent_id),
        dump_every_s: args.dump_every,
        code_version: crate::CODE_VERSION.to_string(),
        ..RunOptions::new(&args.out)
    };
    match execute(&spec, &options, &interrupt) {
        Ok(RunOutcome::Completed(result)) => {
            if quiet() {
                return Ok(ExitCode::SUCCESS);
            }
            // A log that cannot be written (full disk) must not turn a
            // written result into a failure: no eprintln!, which panics.
            let _ = writeln!(
                std::io::stderr(),
                "done: {} particles, {} steps, top wall {:.1} N ({}), k = {}, results in {}",
                result.n_particles,
                result.steps,
                result.top_wall_force_n,
                serde_json::to_value(result.measure_state)
                    .ok()
                    .and_then(|v| v.as_str().map(str::to_string))
                    .unwrap_or_default(),
                result
                    .analysis
                    .contacts
                    .forces
                    .k()
                    .map_or("undefined".to_string(), |k| format!("{k:.3}")),
                args.out.display()
            );
            Ok(ExitCode::SUCCESS)
        }
        Ok(RunOutcome::Interrupted { checkpoint }) => {
            let _ = writeln!(
                std::io::stderr(),
                "interrupted: state saved to {}; run the same command again to resume",
                checkpoint.display()
            );
            Ok(ExitCode::from(EXIT_INTERRUPTED))
        }
        Err(e @ (RunError::Refused(_) | RunError::Checkpoint(_))) => Err(usage(e)),
        Err(e) => Err(e.into()),
    }
}

pub(super) fn analyze(args: AnalyzeArgs) -> Result<ExitCode> {
    match reanalyze(&args.dir) {
        Ok(result) => {
            if quiet() {
                return Ok(ExitCode::SUCCESS);
            }
            eprintln!(
                "analysis of {} rewritten: k = {}, {} force contacts",
                args.dir.display(),
                result
                    .analysis
                    .contacts
                    .forces
                    .k()
                    .map_or("undefined".to_string(), |k| format!("{k:.3}")),
                result.analysis.contacts.forces.n
            );
            Ok(ExitCode::SUCCESS)
        }
        Err(e @ (ReanalysisError::Read { .. } | ReanalysisError::Parse { .. })) => Err(usage(e)),
        Err(e) => Err(e.into()),
    }
}
