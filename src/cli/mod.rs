//! Subcommands of `campaign`, mapped onto library calls. Errors a user can
//! fix (bad input) exit with code 2, failures of a run with code 1.

mod inspect;
mod plan;
mod queue;
mod report;
mod results;
mod slurm;
mod status;
mod submit;

use std::process::ExitCode;

use std::io::{BufWriter, Write};
use std::path::PathBuf;

use anyhow::{Context, Result};
use clap::{Args, Parser, Subcommand};
use serde_json::json;

use crate::dem::scene_file::{SceneError, SceneSpec};
use crate::dem::shape::{PAPER_DIAMETER, ShapeTemplate, critical_sphericity};
use crate::geometry::ShapeKind;
use crate::run::execute::{
    ReanalysisError, RunError, RunOptions, RunOutcome, execute, interrupt_flag, reanalyze,
};
use crate::run::spec::{
    Compression, Domain, Fill, Measure, ParticleCount, RunSpec, SettleRule, TimeStep,
};

/// DEM packings of spherocylinder clusters and campaigns of them.
#[derive(Debug, Parser)]
#[command(
    name = "campaign",
    version,
    about,
    after_help = "Logging: -q shows only warnings and errors, -v adds campaign's debug lines, \
                  -vv also sqlx's SQL statements, -vvv everything. RUST_LOG (e.g. \
                  RUST_LOG=debug), when set, chooses instead; SQL statements then stay off \
                  unless it names sqlx (RUST_LOG=debug,sqlx=debug) or -vv is given."
)]
struct Cli {
    /// Only warnings and errors on standard error: no per-run lines, no
    /// progress (data on standard output is still printed).
    #[arg(short, long, global = true, conflicts_with = "verbose")]
    quiet: bool,
    /// More log lines on standard error; repeat for more (-v, -vv, -vvv).
    #[arg(short, long, global = true, action = clap::ArgAction::Count)]
    verbose: u8,
    #[command(subcommand)]
    command: Command,
}

#[derive(Debug, Subcommand)]
enum Command {
    /// Geometry and mass properties of one particle shape.
    Shape(ShapeArgs),
    /// Run a scene (JSON) and write its trajectory as JSON lines.
    Simulate(SimulateArgs),
    /// One packing run of the study: fill, settle, compress, write results.
    Run(Box<RunArgs>),
    /// Redo the analysis of a finished run from its files.
    Analyze(AnalyzeArgs),
    /// Queue a campaign file's runs and (unless --detach) work them off.
    Submit(submit::SubmitArgs),
    /// The runs of a campaign file and their predicted cost (N, dt, steps,
    /// hours), without touching any database.
    Plan(plan::PlanArgs),
    /// Progress of campaigns: counts, running runs, failures, ETA.
    Status(status::StatusArgs),
    /// One run: spec, state, attempts, directory, wall time and key
    /// results (RUN: run key, unique prefix, or CAMPAIGN:domain:psi:seed).
    Show(inspect::ShowArgs),
    /// Print one run's run.log; --follow keeps printing until the run
    /// ends.
    Logs(inspect::LogsArgs),
    /// Work off queued runs of the database.
    Worker(submit::WorkerArgs),
    /// Cancel a campaign's queued and running runs.
    Cancel(queue::NameArgs),
    /// Queue a campaign's failed (and cancelled) runs again.
    Retry(queue::RetryArgs),
    /// The campaigns of the database.
    List(queue::ListArgs),
    /// k(Ψ) per domain with fits, Ψ_crit, figures and tables of a campaign.
    Report(report::ReportArgs),
    /// A campaign's runs as a table (CSV or JSON), one row per run: spec and
    /// result fields.
    Results(results::ResultsArgs),
    /// Submit a Slurm job array of workers for a campaign.
    Slurm(slurm::SlurmArgs),
    /// Print a shell completion script (e.g. `campaign completions bash >
    /// ~/.local/share/bash-completion/completions/campaign`).
    Completions(CompletionsArgs),
}

#[derive(Debug, Args)]
struct CompletionsArgs {
    /// bash, elvish, fish, powershell or zsh.
    shell: clap_complete::Shell,
}

#[derive(Debug, Args)]
struct RunArgs {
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
    /// Number of particles, or "auto" (default: auto; with the pour fill,
    /// pour until the compressed packing is twice as high as wide).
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
    /// Pour fill: hold particles deeper than this many largest particle
    /// lengths below the bed top fixed while later batches land (0: keep
    /// every particle free) (default: 3).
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
    /// How the domain is filled: pour (batches just above the bed) or
    /// lattice (the paper's single lattice) (default: pour).
    #[arg(long)]
    fill: Option<Fill>,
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
    /// Checkpoint and stop when the parent process dies (used by workers).
    #[arg(long, hide = true)]
    exit_with_parent: bool,
}

#[derive(Debug, Args)]
struct AnalyzeArgs {
    /// Output directory of a finished `campaign run`.
    dir: PathBuf,
}

#[derive(Debug, Args)]
struct SimulateArgs {
    /// Scene file (JSON; its format: docs/scene-format.md).
    scene: PathBuf,
    /// Trajectory output (JSON lines); standard output if absent.
    #[arg(long)]
    out: Option<PathBuf>,
    /// Threads of the simulation.
    #[arg(long, default_value_t = 2)]
    threads: usize,
}

#[derive(Debug, Args)]
struct ShapeArgs {
    /// sphere, cross or star.
    #[arg(long)]
    shape: ShapeKind,
    /// Sphericity Ψ of the union of the arms (or give --aspect-ratio).
    #[arg(
        long,
        conflicts_with = "aspect_ratio",
        required_unless_present = "aspect_ratio"
    )]
    psi: Option<f64>,
    /// Tip-to-tip arm length over element diameter, L/d (or give --psi).
    #[arg(long, allow_negative_numbers = true)]
    aspect_ratio: Option<f64>,
    /// Element diameter d [m].
    #[arg(long, default_value_t = PAPER_DIAMETER)]
    diameter: f64,
    /// Particle density ρ [kg/m³].
    #[arg(long, default_value_t = 1000.0)]
    density: f64,
    /// Print one JSON object instead of a table.
    #[arg(long)]
    json: bool,
}

/// A problem with the user's input: exit code 2.
#[derive(Debug, thiserror::Error)]
#[error("{0}")]
pub struct UsageError(pub String);

/// Entry point of the binary: run the command, print the cause chain of an
/// error and map it to an exit code.
pub fn main() -> ExitCode {
    die_on_closed_pipe();
    let cli = Cli::parse();
    init_logging(cli.quiet, cli.verbose);
    QUIET.store(cli.quiet, std::sync::atomic::Ordering::Relaxed);
    match dispatch(cli) {
        Ok(code) => code,
        Err(err) => {
            let _ = writeln!(std::io::stderr(), "error: {}", error_message(&err));
            if err.chain().any(|cause| cause.is::<UsageError>()) {
                ExitCode::from(2)
            } else {
                ExitCode::from(1)
            }
        }
    }
}

/// The error and its causes on one line (several for lists of problems),
/// each cause once (a cause whose text the message already holds is not
/// repeated: thiserror's `{source}` in a message is also its `source()`),
/// every line cut to 1000 characters with an ellipsis.
fn error_message(err: &anyhow::Error) -> String {
    let mut msg = err.to_string();
    for cause in err.chain().skip(1) {
        let c = cause.to_string();
        if !msg.contains(&c) {
            msg.push_str(": ");
            msg.push_str(&c);
        }
    }
    msg.lines()
        .map(|l| crate::campaign::guard::cut(&crate::campaign::guard::tidy_numbers(l), 1000))
        .collect::<Vec<_>>()
        .join("\n")
}

use crate::run::execute::EXIT_INTERRUPTED;

/// Whether `-q/--quiet` was given.
static QUIET: std::sync::atomic::AtomicBool = std::sync::atomic::AtomicBool::new(false);

/// Whether `-q/--quiet` was given: the commands then leave out their
/// progress lines on standard error.
pub(crate) fn quiet() -> bool {
    QUIET.load(std::sync::atomic::Ordering::Relaxed)
}

/// End the process on a write to a closed pipe (`campaign status | head -1`,
/// `campaign submit … 2>&1 | head -5`) as the signal's default action does,
/// like every Unix tool. Rust programs ignore SIGPIPE, which makes each
/// `println!` into a closed pipe a panic (exit 101), and lets a command
/// whose output only goes through the logger (which drops write errors)
/// work on silently after its reader has gone — a pipeline that "hangs"
/// until the whole campaign is done. Sockets are unaffected: Rust's and
/// tokio's TCP writes pass MSG_NOSIGNAL.
fn die_on_closed_pipe() {
    let always = std::sync::Arc::new(std::sync::atomic::AtomicBool::new(true));
    if let Err(e) =
        signal_hook::flag::register_conditional_default(signal_hook::consts::SIGPIPE, always)
    {
        eprintln!("warning: cannot restore the default action of SIGPIPE: {e}");
    }
}

/// The log filter: RUST_LOG when set (SQL statements still off unless it
/// names sqlx or -vv asks), else from -q/-v.
fn log_filter(quiet: bool, verbose: u8, rust_log: Option<&str>) -> String {
    let sqlx = if verbose >= 2 { "" } else { ",sqlx=warn" };
    match rust_log.map(str::trim).filter(|v| !v.is_empty()) {
        Some(env) if env.contains("sqlx") => env.to_string(),
        Some(env) => format!("{env}{sqlx}"),
        None if quiet => "warn".to_string(),
        None => match verbose {
            0 => "info,sqlx=warn".to_string(),
            1 => "info,granular_campaign=debug,sqlx=warn".to_string(),
            2 => "debug".to_string(),
            _ => "trace".to_string(),
        },
    }
}

fn init_logging(quiet: bool, verbose: u8) {
    let rust_log = std::env::var("RUST_LOG").ok();
    let wanted = log_filter(quiet, verbose, rust_log.as_deref());
    let filter = tracing_subscriber::EnvFilter::try_new(&wanted).unwrap_or_else(|e| {
        eprintln!("warning: RUST_LOG='{wanted}' is not a log filter ({e}); using info");
        tracing_subscriber::EnvFilter::new("info,sqlx=warn")
    });
    let _ = tracing_subscriber::fmt()
        .with_env_filter(filter)
        .with_writer(std::io::stderr)
        .with_ansi(std::io::IsTerminal::is_terminal(&std::io::stderr()))
        .with_target(false)
        // A log that cannot be written (stderr on a full disk) must not
        // end the command: tracing's own complaint would go to stderr by
        // eprintln!, which panics there.
        .log_internal_errors(false)
        .try_init();
}

fn dispatch(cli: Cli) -> Result<ExitCode> {
    match cli.command {
        Command::Shape(args) => shape(args).map(|()| ExitCode::SUCCESS),
        Command::Simulate(args) => simulate(args).map(|()| ExitCode::SUCCESS),
        Command::Run(args) => run(*args),
        Command::Analyze(args) => analyze(args),
        Command::Submit(args) => submit::submit(args),
        Command::Plan(args) => plan::plan(args),
        Command::Status(args) => status::status(args),
        Command::Show(args) => inspect::show(args),
        Command::Logs(args) => inspect::logs(args),
        Command::Worker(args) => submit::worker(args),
        Command::Cancel(args) => queue::cancel(args),
        Command::Retry(args) => queue::retry(args),
        Command::List(args) => queue::list(args),
        Command::Report(args) => report::report(args),
        Command::Results(args) => results::results(args),
        Command::Slurm(args) => slurm::slurm(args),
        Command::Completions(args) => {
            let mut command = <Cli as clap::CommandFactory>::command();
            clap_complete::generate(args.shell, &mut command, "campaign", &mut std::io::stdout());
            Ok(ExitCode::SUCCESS)
        }
    }
}

pub(crate) fn usage(err: impl std::fmt::Display) -> anyhow::Error {
    UsageError(err.to_string()).into()
}

fn shape(args: ShapeArgs) -> Result<()> {
    if !(args.density.is_finite() && args.density > 0.0) {
        return Err(usage(format!(
            "density {} kg/m³ must be positive and finite",
            args.density
        )));
    }
    let template = match (args.psi, args.aspect_ratio) {
        (Some(psi), _) => ShapeTemplate::from_sphericity(args.shape, psi, args.diameter),
        (None, Some(a)) => ShapeTemplate::from_aspect_ratio(args.shape, a, args.diameter),
        (None, None) => unreachable!("clap requires --psi or --aspect-ratio"),
    }
    .map_err(usage)?;
    let inertia = template.inertia(args.density, 1.0);
    let rows: Vec<[f64; 3]> = (0..3)
        .map(|r| [inertia[(r, 0)], inertia[(r, 1)], inertia[(r, 2)]])
        .collect();
    let report = json!({
        "shape": template.kind,
        "psi": template.psi,
        "aspect_ratio": template.aspect_ratio,
        "length_m": template.length(),
        "diameter_m": template.diameter,
        "density_kg_m3": args.density,
        "elements": template.elements.len(),
        "volume_m3": template.volume,
        "surface_area_m2": template.surface_area,
        "mass_kg": template.mass(args.density, 1.0),
        "inertia_kg_m2": rows,
        "interlock_distance_over_length": template.interlock_distance_over_length(),
        "psi_crit_geometric": critical_sphericity(template.kind),
    });
    if args.json {
        println!("{report}");
    } else {
        print_shape_table(&template, &report);
    }
    Ok(())
}

fn print_shape_table(template: &ShapeTemplate, report: &serde_json::Value) {
    let interlock_name = match template.kind {
        ShapeKind::Sphere => "d/L",
        ShapeKind::Cross => "D1/L",
        ShapeKind::Star => "J1/L",
    };
    println!("shape                {}", template.kind);
    println!("sphericity Ψ         {:.6}", template.psi);
    println!("aspect ratio L/d     {:.6}", template.aspect_ratio);
    println!("length L             {:.6e} m", template.length());
    println!("diameter d           {:.6e} m", template.diameter);
    println!("volume               {:.6e} m³", template.volume);
    println!("surface area         {:.6e} m²", template.surface_area);
    println!(
        "mass                 {:.6e} kg",
        report["mass_kg"].as_f64().unwrap_or(f64::NAN)
    );
    println!("inertia (body, CoM)  {}", report["inertia_kg_m2"]);
    println!(
        "{interlock_name:<21}{:.4}",
        template.interlock_distance_over_length()
    );
    match critical_sphericity(template.kind) {
        Some(psi) => println!("geometric Ψ_crit     {psi:.4}"),
        None => println!("geometric Ψ_crit     none (no straight arm part)"),
    }
}

fn simulate(args: SimulateArgs) -> Result<()> {
    crate::campaign::guard::check_threads("--threads", args.threads).map_err(usage)?;
    let text = std::fs::read_to_string(&args.scene)
        .map_err(|e| usage(format!("cannot read scene {}: {e}", args.scene.display())))?;
    let scene =
        SceneSpec::from_json(&text).map_err(|e| usage(format!("{}: {e}", args.scene.display())))?;
    // Bounded before the output file is created (issue 17 (3)).
    if let Some(p) = crate::campaign::guard::scene_step_problems(scene.dt, scene.duration) {
        return Err(usage(format!("{}: {p}", args.scene.display())));
    }
    let mut out: Box<dyn Write> = match &args.out {
        Some(path) => Box::new(BufWriter::new(
            std::fs::File::create(path)
                .with_context(|| format!("cannot create {}", path.display()))?,
        )),
        None => Box::new(BufWriter::new(std::io::stdout().lock())),
    };
    match scene.run(args.threads, &mut out) {
        Ok(_) => Ok(()),
        Err(e @ SceneError::Invalid(_)) => Err(usage(format!("{}: {e}", args.scene.display()))),
        Err(e) => Err(e).with_context(|| format!("scene {}", args.scene.display())),
    }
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
         compression => spec.compression, freeze_depth => spec.freeze_depth,
         hold_time => spec.hold_time, settle => spec.settle, dt => spec.dt, fill => spec.fill,
         measure => spec.measure, equilibrium_cap => spec.equilibrium_cap, density => spec.material.density, kn => spec.material.kn, kt => spec.material.kt,
         eta_n => spec.material.eta_n, eta_t => spec.material.eta_t, mu => spec.material.mu,
         diameter => spec.material.diameter);
    if args.shape.is_some() {
        spec.shape = args.shape;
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

fn run(args: RunArgs) -> Result<ExitCode> {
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
                    .k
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

fn analyze(args: AnalyzeArgs) -> Result<ExitCode> {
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
                    .k
                    .map_or("undefined".to_string(), |k| format!("{k:.3}")),
                result.analysis.n_force_contacts
            );
            Ok(ExitCode::SUCCESS)
        }
        Err(e @ (ReanalysisError::Read { .. } | ReanalysisError::Parse { .. })) => Err(usage(e)),
        Err(e) => Err(e.into()),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use clap::CommandFactory;

    /// Every argument of every subcommand: its help text, and whether a
    /// value-taking optional argument says what happens without it.
    fn problems(cmd: &clap::Command, path: &str, out: &mut Vec<String>) {
        for arg in cmd.get_arguments() {
            let id = arg.get_id().as_str();
            if matches!(id, "help" | "version") || arg.is_hide_set() {
                continue;
            }
            let help = arg.get_help().map(|h| h.to_string()).unwrap_or_default();
            if help.trim().is_empty() {
                out.push(format!("{path} {id}: no help text"));
                continue;
            }
            let takes_value = arg.get_num_args().is_some_and(|n| n.takes_values());
            if takes_value && arg.is_hide_default_value_set() {
                out.push(format!("{path} {id}: hides its default"));
            }
            let says_default = ["default", "absent", "or give", "required", "repeatable"]
                .iter()
                .any(|w| help.contains(w));
            if takes_value
                && !arg.is_positional()
                && !arg.is_required_set()
                && arg.get_default_values().is_empty()
                && !says_default
            {
                out.push(format!(
                    "{path} --{id}: optional, no default value, and its help does not say what happens without it: {help}"
                ));
            }
        }
        for sub in cmd.get_subcommands() {
            problems(sub, &format!("{path} {}", sub.get_name()), out);
        }
    }

    #[test]
    fn every_flag_has_help_and_shows_its_default() {
        let mut cli = Cli::command();
        cli.build(); // settles each argument's number of values
        let mut out = Vec::new();
        problems(&cli, "campaign", &mut out);
        assert!(out.is_empty(), "{}", out.join("\n"));
        // The check above did look at value-taking arguments.
        let run = cli.find_subcommand("run").unwrap();
        let dt = run.get_arguments().find(|a| a.get_id() == "dt").unwrap();
        assert!(dt.get_num_args().is_some_and(|n| n.takes_values()));
    }

    #[test]
    fn run_help_defaults_are_the_paper_spec() {
        let spec = RunSpec::paper(Domain::TwoD, 0.7, 1);
        let m = &spec.material;
        let expected = [
            ("seed", spec.seed as f64),
            ("target_force", spec.target_force),
            ("compression_speed", spec.compression_speed),
            ("hold_time", spec.hold_time),
            ("equilibrium_cap", spec.equilibrium_cap),
            ("density", m.density),
            ("kn", m.kn),
            ("kt", m.kt),
            ("eta_n", m.eta_n),
            ("eta_t", m.eta_t),
            ("mu", m.mu),
            ("diameter", m.diameter),
        ];
        let cli = Cli::command();
        let run = cli.find_subcommand("run").unwrap();
        for (id, value) in expected {
            let arg = run.get_arguments().find(|a| a.get_id() == id).unwrap();
            let help = arg.get_help().unwrap().to_string().replace('\n', " ");
            let shown = help
                .split("default: ")
                .nth(1)
                .and_then(|t| t.split([')', ',']).next())
                .unwrap_or_else(|| panic!("--{id}: no default in {help}"));
            assert_eq!(
                shown.trim().parse::<f64>().unwrap(),
                value,
                "--{id}: {help}"
            );
        }
    }

    /// The defaults that are words, not numbers.
    #[test]
    fn run_help_names_the_default_protocol() {
        let spec = RunSpec::paper(Domain::TwoD, 0.7, 1);
        let word = |v: &dyn erased::Named| v.name();
        let expected = [
            ("fill", word(&spec.fill)),
            ("measure", word(&spec.measure)),
            ("settle", word(&spec.settle)),
            ("dt", "auto".to_string()),
            ("n", "auto".to_string()),
        ];
        assert_eq!(spec.dt, TimeStep::Auto);
        assert_eq!(spec.n, ParticleCount::Auto);
        let cli = Cli::command();
        let run = cli.find_subcommand("run").unwrap();
        for (id, value) in expected {
            let arg = run.get_arguments().find(|a| a.get_id() == id).unwrap();
            let help = arg.get_help().unwrap().to_string().replace('\n', " ");
            assert!(
                help.contains(&format!("default: {value}")),
                "--{id}: {help}"
            );
        }
    }

    /// Serde names of the protocol enums, for the help test.
    mod erased {
        pub trait Named {
            fn name(&self) -> String;
        }
        impl<T: serde::Serialize> Named for T {
            fn name(&self) -> String {
                serde_json::to_value(self)
                    .ok()
                    .and_then(|v| v.as_str().map(str::to_string))
                    .unwrap_or_default()
            }
        }
    }

    #[test]
    fn log_filter_keeps_sql_off_unless_asked() {
        assert_eq!(log_filter(false, 0, None), "info,sqlx=warn");
        assert_eq!(log_filter(true, 0, None), "warn");
        assert_eq!(
            log_filter(false, 1, None),
            "info,granular_campaign=debug,sqlx=warn"
        );
        assert_eq!(log_filter(false, 2, None), "debug");
        assert_eq!(log_filter(false, 3, None), "trace");
        assert_eq!(log_filter(false, 0, Some("debug")), "debug,sqlx=warn");
        assert_eq!(log_filter(false, 2, Some("debug")), "debug");
        assert_eq!(
            log_filter(false, 0, Some("debug,sqlx=debug")),
            "debug,sqlx=debug"
        );
        assert_eq!(log_filter(false, 0, Some("  ")), "info,sqlx=warn");
    }

    #[test]
    fn quiet_and_verbose_are_global_and_exclusive() {
        let cli = Cli::try_parse_from(["campaign", "list", "-vv"]).unwrap();
        assert_eq!(cli.verbose, 2);
        let cli = Cli::try_parse_from(["campaign", "-q", "list"]).unwrap();
        assert!(cli.quiet);
        assert!(Cli::try_parse_from(["campaign", "-q", "-v", "list"]).is_err());
    }
}
