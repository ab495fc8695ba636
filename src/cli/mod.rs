//! Subcommands of `campaign`, mapped onto library calls. Errors a user can
//! fix (bad input) exit with code 2, failures of a run with code 1.

mod calibrate;
mod export;
mod import;
mod inspect;
mod logging;
mod plan;
mod plot;
mod queue;
mod refine;
mod report;
mod results;
mod run;
mod shape;
mod simulate;
mod slurm;
mod status;
mod submit;

use std::process::ExitCode;

use std::io::Write;

use anyhow::Result;
use clap::{Args, Parser, Subcommand};

use logging::init_logging;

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
    Shape(shape::ShapeArgs),
    /// Run a scene (JSON) and write its trajectory as JSON lines.
    Simulate(simulate::SimulateArgs),
    /// One packing run of the study: fill, settle, compress, write results.
    Run(Box<run::RunArgs>),
    /// Redo the analysis of a finished run from its files.
    Analyze(run::AnalyzeArgs),
    /// Queue a campaign file's runs and (unless --detach) work them off.
    Submit(submit::SubmitArgs),
    /// The runs of a campaign file and their predicted cost (N, dt, steps,
    /// hours at this machine's rates: the database's finished runs on this
    /// host, else `campaign calibrate`'s, else built-in), writing nothing.
    Plan(plan::PlanArgs),
    /// Measure this machine's particle-step rates (spheres, crosses, stars
    /// on 1 and 2 threads, at most about a minute) for plans and ETAs.
    Calibrate(calibrate::CalibrateArgs),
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
    /// Add runs where a campaign's study is least certain: new Ψ inside
    /// Ψ_crit's interval, or further seeds where k's interval is widest;
    /// one round, or rounds until the interval is narrow enough.
    Refine(refine::RefineArgs),
    /// A campaign's runs as a table (CSV, JSON or Parquet), one row per run:
    /// spec and result fields.
    Results(results::ResultsArgs),
    /// One run's figures: P(f) with its fits, P(i), and the packing
    /// coloured by stress (PNG and SVG).
    Plot(plot::PlotArgs),
    /// Submit a Slurm job array of workers for a campaign.
    Slurm(slurm::SlurmArgs),
    /// Write one archive of a campaign for `campaign import`: its campaign
    /// file and queue rows, every run's attempts, every finished run's
    /// result.json and run.log; --with-packings adds the finished runs'
    /// packing files, --with-checkpoints the unfinished runs' checkpoints.
    Export(export::ExportArgs),
    /// Load an archive of `campaign export` into this database and its run
    /// directories, after checking it whole; importing it again changes
    /// nothing, runs that conflict with this database's refuse it.
    Import(import::ImportArgs),
    /// Print a shell completion script (e.g. `campaign completions bash >
    /// ~/.local/share/bash-completion/completions/campaign`).
    Completions(CompletionsArgs),
}

#[derive(Debug, Args)]
struct CompletionsArgs {
    /// bash, elvish, fish, powershell or zsh.
    shell: clap_complete::Shell,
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

fn dispatch(cli: Cli) -> Result<ExitCode> {
    match cli.command {
        Command::Shape(args) => shape::shape(args).map(|()| ExitCode::SUCCESS),
        Command::Simulate(args) => simulate::simulate(args).map(|()| ExitCode::SUCCESS),
        Command::Run(args) => run::run(*args),
        Command::Analyze(args) => run::analyze(args),
        Command::Submit(args) => submit::submit(args),
        Command::Plan(args) => plan::plan(args),
        Command::Calibrate(args) => calibrate::calibrate(args),
        Command::Status(args) => status::status(args),
        Command::Show(args) => inspect::show(args),
        Command::Logs(args) => inspect::logs(args),
        Command::Worker(args) => submit::worker(args),
        Command::Cancel(args) => queue::cancel(args),
        Command::Retry(args) => queue::retry(args),
        Command::List(args) => queue::list(args),
        Command::Report(args) => report::report(args),
        Command::Refine(args) => refine::refine(args),
        Command::Results(args) => results::results(args),
        Command::Plot(args) => plot::plot(args),
        Command::Slurm(args) => slurm::slurm(args),
        Command::Export(args) => export::export(args),
        Command::Import(args) => import::import(args),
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

#[cfg(test)]
mod tests {
    use super::*;
    use crate::run::spec::{Domain, ParticleCount, RunSpec, TimeStep};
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
    fn quiet_and_verbose_are_global_and_exclusive() {
        let cli = Cli::try_parse_from(["campaign", "list", "-vv"]).unwrap();
        assert_eq!(cli.verbose, 2);
        let cli = Cli::try_parse_from(["campaign", "-q", "list"]).unwrap();
        assert!(cli.quiet);
        assert!(Cli::try_parse_from(["campaign", "-q", "-v", "list"]).is_err());
    }
}
