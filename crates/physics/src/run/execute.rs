//! Executing a run: checkpoints (periodic, and on SIGINT/SIGTERM), progress
//! display, and the files of a finished run (`result.json`, `packing.json`,
//! `packing.vtu`, `contacts.vtp`, `contacts.csv`).

use crate::atomic_file::{write_atomically, write_bytes_atomically};
use std::io::IsTerminal;
use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

use serde_json::Value;

use super::dir::RunDir;
use super::progress::{PhaseMarks, RateMark, RunProgress};
use super::protocol::{HEIGHT_RULE, MeasureState, PackingRun, Phase, RunCheckpoint, SpecRefused};
use super::result::{PhaseSteps, RunResult, RunWarnings, SCHEMA_VERSION};
use super::series::{FrameSeries, write_collection};
use super::spec::RunSpec;
use crate::analysis::{Analysis, AnalysisInput, analyze};
use crate::dem::checkpoint::{
    CheckpointError, SpecHash, read_checkpoint, spec_hash, write_checkpoint,
};
use crate::dem::output::{save_contacts_csv, save_contacts_vtp, save_packing_vtu};
use crate::dem::packing::Packing;
use crate::dem::scene::SimError;
use crate::dem::stage_timer::StageSeconds;
use crate::digest::{hex, sha256};

/// Largest overlap the paper allows, over the element diameter (5 %).
pub const PAPER_OVERLAP_BOUND: f64 = 0.05;

/// Exit status of `campaign run` stopped by SIGINT/SIGTERM after writing
/// its checkpoint (sysexits' EX_TEMPFAIL: try again later); the worker
/// reads it as "interrupted, queue again".
pub const EXIT_INTERRUPTED: u8 = 75;

/// Steps between two looks at the clock, the interrupt flag and progress.
const CHUNK: u64 = 200;

/// How a run is executed (none of this changes the physics).
#[derive(Debug, Clone)]
pub struct RunOptions {
    pub out_dir: PathBuf,
    pub threads: usize,
    /// Where checkpoints go; `None` means `out_dir/checkpoint.bin`.
    pub checkpoint: Option<PathBuf>,
    /// Wall time between checkpoints.
    pub checkpoint_every: Duration,
    /// Ignore (and overwrite) an existing checkpoint.
    pub fresh: bool,
    /// Draw a progress bar (terminal) instead of log lines.
    pub progress_bar: bool,
    /// Treat the death of this parent process like SIGTERM (checkpoint and
    /// stop): a run started by a worker must not outlive it.
    pub parent_pid: Option<u32>,
    /// Write a frame of the packing every so many simulated seconds, and
    /// `packing.pvd` listing them ([`super::series`]).
    pub dump_every_s: Option<f64>,
    /// The code that runs it, written into `result.json` as
    /// `code_version`: the binary's commit stamp (`granular_stamp`), which
    /// this crate does not know of itself.
    pub code_version: String,
}

impl RunOptions {
    /// Checkpoint path, defaults applied.
    pub fn checkpoint_path(&self) -> PathBuf {
        self.checkpoint
            .clone()
            .unwrap_or_else(|| RunDir::new(&self.out_dir).checkpoint())
    }

    /// Defaults for `out_dir`: 2 threads, checkpoints every 5 minutes, a
    /// progress bar only on a terminal, the code named by this crate's
    /// version alone (`0.1.0+unknown`: the caller sets the commit).
    pub fn new(out_dir: impl Into<PathBuf>) -> Self {
        RunOptions {
            out_dir: out_dir.into(),
            threads: 2,
            checkpoint: None,
            checkpoint_every: Duration::from_secs(300),
            fresh: false,
            progress_bar: std::io::stderr().is_terminal(),
            parent_pid: None,
            dump_every_s: None,
            code_version: concat!(env!("CARGO_PKG_VERSION"), "+unknown").to_string(),
        }
    }
}

/// How a run ended.
#[derive(Debug)]
pub enum RunOutcome {
    /// Finished; `result.json`'s content.
    Completed(Box<RunResult>),
    /// Stopped by a signal after writing the checkpoint.
    Interrupted { checkpoint: PathBuf },
}

/// Why a run failed.
#[derive(Debug, thiserror::Error)]
pub enum RunError {
    #[error(transparent)]
    Refused(#[from] SpecRefused),
    #[error("{0} (or pass --fresh to start over)")]
    Checkpoint(#[from] CheckpointError),
    #[error("simulation failed: {0}")]
    Simulation(#[from] SimError),
    #[error("cannot write {path}: {source}")]
    Output {
        path: PathBuf,
        source: std::io::Error,
    },
}

/// Run (or resume) `spec` to the end, unless `interrupt` is raised first.
pub fn execute(
    spec: &RunSpec,
    options: &RunOptions,
    interrupt: &AtomicBool,
) -> Result<RunOutcome, RunError> {
    let problems = spec.problems();
    if !problems.is_empty() {
        return Err(SpecRefused(problems).into());
    }
    create_dir(&options.out_dir)?;
    let hash = spec_hash(&spec.canonical_json());
    let checkpoint_path = options.checkpoint_path();
    let (mut run, mut previous_wall) = start_or_resume(spec, options, &checkpoint_path, &hash)?;
    tracing::info!("{}", run.describe());
    let started = Instant::now();
    let start_particle_steps = run.state.particle_steps;
    let mark_now = |run: &PackingRun, wall: f64| RateMark {
        wall_time_s: wall,
        particle_steps: run.state.particle_steps,
    };
    let mut marks = PhaseMarks::new(run.state.phase, mark_now(&run, previous_wall));
    let mut last_checkpoint = Instant::now();
    let mut progress = Progress::new(options.progress_bar);
    let mut series = match options.dump_every_s {
        Some(every) => Some(
            FrameSeries::new(every, run.sim.time).map_err(|problem| SpecRefused(vec![problem]))?,
        ),
        None => None,
    };
    let output_error = |path: PathBuf| move |source| RunError::Output { path, source };
    if let Some(series) = series.as_mut() {
        series
            .after_chunk(&run, &options.out_dir)
            .map_err(output_error(RunDir::new(&options.out_dir).series()))?;
    }
    loop {
        let phase = run.advance(CHUNK)?;
        if let Some(series) = series.as_mut() {
            series
                .after_chunk(&run, &options.out_dir)
                .map_err(output_error(RunDir::new(&options.out_dir).series()))?;
        }
        progress.show(&run, started);
        if phase == Phase::Done {
            break;
        }
        let wall = previous_wall + started.elapsed().as_secs_f64();
        marks.observe(phase, mark_now(&run, wall));
        write_progress(&options.out_dir, &run, wall, &marks);
        let orphaned = options
            .parent_pid
            .is_some_and(|p| std::os::unix::process::parent_id() != p);
        if interrupt.load(Ordering::Relaxed) || orphaned {
            write_checkpoint(&checkpoint_path, &hash, &run.checkpoint(wall))?;
            progress.finish(&format!(
                "interrupted; checkpoint {}",
                checkpoint_path.display()
            ));
            return Ok(RunOutcome::Interrupted {
                checkpoint: checkpoint_path,
            });
        }
        if last_checkpoint.elapsed() >= options.checkpoint_every {
            write_checkpoint(&checkpoint_path, &hash, &run.checkpoint(wall))?;
            last_checkpoint = Instant::now();
        }
    }
    let attempt_wall = started.elapsed().as_secs_f64();
    previous_wall += attempt_wall;
    let rate = (run.state.particle_steps - start_particle_steps) as f64 / attempt_wall.max(1e-9);
    let packing = Packing::of(&run.sim);
    let analysis = analyze(&packing, &analysis_input(&run.spec, run.template.length()));
    let result = run_result(
        &run,
        &packing,
        &hash,
        previous_wall,
        rate,
        analysis,
        &options.code_version,
    );
    write_outputs(&options.out_dir, &packing, &result)?;
    if series.is_some() {
        write_collection(&options.out_dir, run.dt, run.sim.time)
            .map_err(output_error(RunDir::new(&options.out_dir).pvd()))?;
    }
    if let Some(stages) = &result.stage_seconds {
        tracing::info!("{}", describe_stages(stages, attempt_wall));
    }
    if checkpoint_path.exists() {
        std::fs::remove_file(&checkpoint_path).map_err(|source| RunError::Output {
            path: checkpoint_path.clone(),
            source,
        })?;
    }
    let done = RunProgress {
        phase: Phase::Done,
        fraction: 1.0,
        ..progress_of(&run, previous_wall, &marks)
    };
    let _ = done.write(&RunDir::new(&options.out_dir));
    progress.finish("done");
    Ok(RunOutcome::Completed(Box::new(result)))
}

/// "step stages: contacts 61 %, gather 17 %, …" of the attempt's wall
/// time, largest first.
fn describe_stages(stages: &StageSeconds, attempt_wall: f64) -> String {
    let mut named = stages.named();
    named.sort_by(|a, b| b.1.total_cmp(&a.1));
    let shares: Vec<String> = named
        .iter()
        .map(|(name, s)| format!("{name} {:.0} %", 100.0 * s / attempt_wall.max(1e-9)))
        .collect();
    format!(
        "step stages ({:.0} % of this attempt's {attempt_wall:.0} s): {}",
        100.0 * stages.total() / attempt_wall.max(1e-9),
        shares.join(", ")
    )
}

fn create_dir(dir: &Path) -> Result<(), RunError> {
    std::fs::create_dir_all(dir).map_err(|source| RunError::Output {
        path: dir.to_path_buf(),
        source,
    })
}

/// Why the checkpoint at `path` cannot resume `spec` (not a checkpoint,
/// another format version, corrupt, another spec), or `None` when it can,
/// or when it cannot be read at all (the run itself then says why).
pub fn checkpoint_rejection(spec: &RunSpec, path: &Path) -> Option<String> {
    let hash = spec_hash(&spec.canonical_json());
    match read_checkpoint::<RunCheckpoint>(path, &hash) {
        Ok(_) | Err(CheckpointError::Io { .. }) => None,
        Err(e) => Some(format!("it failed verification: {e}")),
    }
}

/// A fresh run, or the run of the existing checkpoint with its earlier
/// wall time.
fn start_or_resume(
    spec: &RunSpec,
    options: &RunOptions,
    path: &Path,
    hash: &SpecHash,
) -> Result<(PackingRun, f64), RunError> {
    if options.fresh || !path.exists() {
        return Ok((PackingRun::new(spec, options.threads)?, 0.0));
    }
    let checkpoint: RunCheckpoint = read_checkpoint(path, hash)?;
    let wall = checkpoint.wall_time_s;
    tracing::info!(
        "resuming from {} at step {}",
        path.display(),
        checkpoint.simulation.step
    );
    Ok((PackingRun::resume(spec, checkpoint, options.threads)?, wall))
}

/// SHA-256 over the bytes (little endian) of every particle's position,
/// orientation, velocity and angular momentum: equal hashes mean
/// bit-identical packings.
pub fn final_state_hash(run: &PackingRun) -> String {
    let mut bytes = Vec::with_capacity(run.sim.len() * 13 * 8);
    for b in &run.sim.bodies {
        let q = b.orientation.quaternion();
        let quaternion = [q.w, q.i, q.j, q.k];
        let values = b
            .position
            .iter()
            .chain(quaternion.iter())
            .chain(b.velocity.iter())
            .chain(b.angular_momentum.iter());
        for v in values {
            bytes.extend_from_slice(&v.to_le_bytes());
        }
    }
    hex(&sha256(&bytes))
}

fn run_result(
    run: &PackingRun,
    packing: &Packing,
    hash: &SpecHash,
    wall_time: f64,
    rate: f64,
    analysis: Analysis,
    code_version: &str,
) -> RunResult {
    let spec = run.spec.resolved();
    let d = spec.material.diameter;
    let dt = run.dt;
    let state = &run.state;
    let compress_start = state.compress_start.unwrap_or(run.sim.step);
    let reached = state.target_reached.unwrap_or(run.sim.step);
    let weight = run.weight();
    let pair_contacts = packing.contacts.iter().filter(|c| c.j.is_some()).count();
    let side_force: f64 = packing
        .contacts
        .iter()
        .filter(|c| c.wall.is_some_and(|w| w > super::domain::TOP))
        .map(|c| c.normal_force)
        .sum();
    let max_overlap = packing
        .contacts
        .iter()
        .map(|c| c.overlap)
        .fold(0.0, f64::max)
        / d;
    let height = run.top_wall_height();
    let height_over_width = height / run.geometry.width;
    if max_overlap > PAPER_OVERLAP_BOUND {
        tracing::warn!(
            "largest overlap {max_overlap:.4} d exceeds the paper's bound {PAPER_OVERLAP_BOUND} d"
        );
    }
    let mut warnings = RunWarnings::default();
    if height_over_width < HEIGHT_RULE {
        warnings.below_height_rule = Some(format!(
            "the compressed packing is {height_over_width:.3} widths high, below the paper's rule of {HEIGHT_RULE} (more particles: a larger n, or n = \"auto\" with the drop or pour fill)"
        ));
    }
    if state.measure_state == Some(MeasureState::CapReached) {
        warnings.measured_at_cap = Some(format!(
            "the packing was not static within equilibrium_cap = {} s (unbalanced-force ratio {}, top force {:.1} N for {} N): measured at the cap",
            spec.equilibrium_cap,
            state
                .unbalanced_force_ratio
                .map_or("undefined".to_string(), |r| format!("{r:.3}")),
            run.top_wall_force(),
            spec.target_force
        ));
    }
    RunResult {
        schema_version: SCHEMA_VERSION,
        spec_hash: hex(hash),
        code_version: code_version.to_string(),
        domain: spec.domain,
        shape: spec.shape(),
        psi: run.template.psi,
        aspect_ratio: run.template.aspect_ratio,
        seed: spec.seed,
        n_particles: run.sim.len(),
        steps: run.sim.step,
        particle_steps: state.particle_steps,
        phase_steps: PhaseSteps {
            fill: state.settle_start,
            settle: compress_start - state.settle_start,
            compress: reached - compress_start,
            measure: run.sim.step - reached,
        },
        sim_time_s: run.sim.time,
        wall_time_s: wall_time,
        particle_steps_per_s: rate,
        stage_seconds: run.sim.stage_seconds(),
        threads: run.sim.settings.threads,
        dt_s: dt,
        fill: spec.fill,
        fill_height_m: state.fill_height,
        lattice_height_m: run.lattice_height,
        pour_batches: state.pour.as_ref().map(|p| p.batches),
        pour_top_ups: state.pour.as_ref().map(|p| p.top_ups),
        max_impact_speed_m_s: Some(state.impact.max_speed),
        settle_time_s: (compress_start - state.settle_start) as f64 * dt,
        settled_early: state.settled_early,
        compress_time_s: (reached - compress_start) as f64 * dt,
        wall_slowed_time_s: state.wall_slowed_steps as f64 * dt,
        hold_time_s: (run.sim.step - reached) as f64 * dt,
        measure_state: state.measure_state.unwrap_or(MeasureState::FirstReach),
        unbalanced_force_ratio: state.unbalanced_force_ratio,
        final_height_m: height,
        width_m: run.geometry.width,
        height_over_width,
        top_wall_force_n: run.top_wall_force(),
        bottom_wall_force_n: run.bottom_wall_force(),
        side_wall_force_n: side_force,
        total_weight_n: weight,
        weight_over_load: weight / spec.target_force,
        max_overlap_over_d: max_overlap,
        overlap_exceeds_paper_bound: max_overlap > PAPER_OVERLAP_BOUND,
        kinetic_energy_j: run.sim.kinetic_energy(),
        n_contacts: pair_contacts,
        n_wall_contacts: packing.contacts.len() - pair_contacts,
        final_state_hash: final_state_hash(run),
        warnings,
        analysis,
        spec,
    }
}

/// What the analysis needs of a run's spec.
pub fn analysis_input(spec: &RunSpec, nominal_length: f64) -> AnalysisInput {
    AnalysisInput {
        domain: spec.domain,
        nominal_length,
        diameter: spec.material.diameter,
    }
}

/// `packing.json`, then the analysis outputs. The packing is serialized
/// straight into the file: built as a `serde_json::Value` first, a
/// paper-size packing (14,811 stars, a 55 MB file) took some 190 MB of
/// memory at the end of the run, eleven times what the simulation holds.
fn write_outputs(dir: &Path, packing: &Packing, result: &RunResult) -> Result<(), RunError> {
    let path = RunDir::new(dir).packing();
    write_atomically(&path, |w| {
        serde_json::to_writer_pretty(w, packing).map_err(std::io::Error::other)
    })
    .map_err(|source| RunError::Output { path, source })?;
    write_analysis_outputs(dir, packing, result)
}

/// `packing.vtu` (with the per-particle stress invariant when there is
/// one), `contacts.vtp`, `contacts.csv` and `result.json`.
pub fn write_analysis_outputs(
    dir: &Path,
    packing: &Packing,
    result: &RunResult,
) -> Result<(), RunError> {
    let err = |path: PathBuf| move |source| RunError::Output { path, source };
    let files = RunDir::new(dir);
    let vtu = files.packing_vtu();
    let invariant = &result.analysis.stress_invariant;
    let invariant = (invariant.len() == packing.particles.len()).then_some(&invariant[..]);
    save_packing_vtu(packing, invariant, &vtu).map_err(err(vtu))?;
    let vtp = files.contacts_vtp();
    save_contacts_vtp(packing, &vtp).map_err(err(vtp))?;
    let csv = files.contacts_csv();
    save_contacts_csv(packing, &csv).map_err(err(csv))?;
    let result_path = files.result();
    write_json(&result_path, &result.to_value()).map_err(err(result_path))
}

/// `progress.json` in the run directory, for workers: phase, fraction,
/// simulated time, step, particle-steps and wall time `wall` [s] so far,
/// and where this attempt's current and dense phases began (`marks`).
/// Written at most every two seconds.
fn write_progress(dir: &Path, run: &PackingRun, wall: f64, marks: &PhaseMarks) {
    use std::sync::Mutex;
    static LAST: Mutex<Option<Instant>> = Mutex::new(None);
    let Ok(mut last) = LAST.lock() else { return };
    if last.is_some_and(|t| t.elapsed() < Duration::from_secs(2)) {
        return;
    }
    *last = Some(Instant::now());
    // Progress is advisory: a failed write must not stop the run.
    let _ = progress_of(run, wall, marks).write(&RunDir::new(dir));
}

/// Where `run` is, with `wall` [s] of wall time spent on it so far. Once
/// the fill is over every particle moves each step, so the fill's
/// particle-steps are the total less N per step since.
fn progress_of(run: &PackingRun, wall: f64, marks: &PhaseMarks) -> RunProgress {
    let state = &run.state;
    let n = run.sim.len() as u64;
    let since_fill = run.sim.step.saturating_sub(state.settle_start);
    let phase_start_step = match state.phase {
        Phase::Fill => 0,
        Phase::Settle => state.settle_start,
        Phase::Compress => state.compress_start.unwrap_or(state.settle_start),
        Phase::Equilibrate | Phase::Hold | Phase::Done => state
            .target_reached
            .or(state.compress_start)
            .unwrap_or(state.settle_start),
    };
    RunProgress {
        phase: state.phase,
        fraction: run.progress(),
        sim_time_s: run.sim.time,
        step: run.sim.step,
        n_particles: Some(run.sim.len()),
        particle_steps: Some(state.particle_steps),
        fill_particle_steps: (state.phase != Phase::Fill)
            .then(|| state.particle_steps.saturating_sub(n * since_fill)),
        wall_time_s: Some(wall),
        phase_start_step: Some(phase_start_step),
        threads: Some(run.sim.settings.threads),
        phase_cap_step: match state.phase {
            Phase::Settle => Some(state.settle_steps),
            Phase::Equilibrate => state.equilibrium_cap_step,
            _ => None,
        },
        phase_mark: Some(marks.marks().0),
        dense_mark: marks.marks().1,
    }
}

/// Write JSON atomically (`atomic_file`): readers never see half a file.
pub fn write_json(path: &Path, value: &Value) -> std::io::Result<()> {
    let bytes = serde_json::to_vec_pretty(value).map_err(std::io::Error::other)?;
    write_bytes_atomically(path, &bytes)
}

/// Progress: a bar with phase, simulated time and ETA on a terminal, a log
/// line every 10 s and at the start of each phase otherwise (a worker's
/// run.log).
struct Progress {
    bar: Option<indicatif::ProgressBar>,
    last_line: Instant,
    /// Phase of the last log line.
    last_phase: Option<&'static str>,
}

impl Progress {
    fn new(bar: bool) -> Self {
        let bar = bar.then(|| {
            let b = indicatif::ProgressBar::new(1000);
            b.set_style(
                indicatif::ProgressStyle::with_template(
                    "{prefix:>9} [{bar:40}] {percent:>3}% {msg} ETA {eta}",
                )
                .unwrap_or_else(|_| indicatif::ProgressStyle::default_bar())
                .progress_chars("=> "),
            );
            b
        });
        Progress {
            bar,
            last_line: Instant::now(),
            last_phase: None,
        }
    }

    fn show(&mut self, run: &PackingRun, started: Instant) {
        let fraction = run.progress();
        let phase = run.state.phase.name();
        let message = format!(
            "t = {:.4} s, top force {:.1} N",
            run.sim.time,
            run.top_wall_force()
        );
        match &self.bar {
            Some(bar) => {
                if bar.prefix() != phase {
                    bar.reset();
                    bar.set_prefix(phase);
                }
                bar.set_position((fraction * 1000.0) as u64);
                bar.set_message(message);
            }
            None if self.last_line.elapsed() >= Duration::from_secs(10)
                || self.last_phase != Some(phase) =>
            {
                tracing::info!(
                    "{phase} {:.0}% {message}, wall {:.0} s",
                    fraction * 100.0,
                    started.elapsed().as_secs_f64()
                );
                self.last_line = Instant::now();
                self.last_phase = Some(phase);
            }
            None => {}
        }
    }

    fn finish(&self, message: &str) {
        match &self.bar {
            Some(bar) => bar.finish_with_message(message.to_string()),
            None => tracing::info!("{message}"),
        }
    }
}

/// A flag raised by SIGINT or SIGTERM.
pub fn interrupt_flag() -> std::io::Result<Arc<AtomicBool>> {
    let flag = Arc::new(AtomicBool::new(false));
    for signal in [signal_hook::consts::SIGINT, signal_hook::consts::SIGTERM] {
        signal_hook::flag::register(signal, flag.clone())?;
    }
    Ok(flag)
}

/// Why `campaign analyze` cannot redo a run's analysis.
#[derive(Debug, thiserror::Error)]
pub enum ReanalysisError {
    #[error(
        "cannot read {path}: {source} (is this the output directory of a finished `campaign run`?)"
    )]
    Read {
        path: PathBuf,
        source: std::io::Error,
    },
    #[error("{path} is not valid: {source}")]
    Parse {
        path: PathBuf,
        source: serde_json::Error,
    },
    #[error(transparent)]
    Write(#[from] RunError),
}

/// Redo the analysis of a finished run from its files (`packing.json`,
/// `result.json`) and rewrite `result.json` and the VTK/CSV files.
pub fn reanalyze(dir: &Path) -> Result<RunResult, ReanalysisError> {
    let read = |name: &str| -> Result<String, ReanalysisError> {
        let path = dir.join(name);
        std::fs::read_to_string(&path).map_err(|source| ReanalysisError::Read { path, source })
    };
    let parse_error = |name: &str| {
        let path = dir.join(name);
        move |source| ReanalysisError::Parse { path, source }
    };
    let mut result =
        RunResult::from_json(&read("result.json")?).map_err(parse_error("result.json"))?;
    let packing: Packing =
        serde_json::from_str(&read("packing.json")?).map_err(parse_error("packing.json"))?;
    let length = result.aspect_ratio * result.spec.material.diameter;
    // The run's warnings (height rule, measurement) stay as they are.
    result.analysis = analyze(&packing, &analysis_input(&result.spec, length));
    write_analysis_outputs(dir, &packing, &result)?;
    Ok(result)
}
