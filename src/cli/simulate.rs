//! `campaign simulate`: run a scene file and write its trajectory as JSON
//! lines.

use std::io::{BufWriter, Write};
use std::path::PathBuf;

use anyhow::{Context, Result};
use clap::Args;

use super::usage;
use crate::dem::scene_file::{SceneError, SceneSpec};

#[derive(Debug, Args)]
pub(super) struct SimulateArgs {
    /// Scene file (JSON; its format: docs/scene-format.md).
    scene: PathBuf,
    /// Trajectory output (JSON lines); standard output if absent.
    #[arg(long)]
    out: Option<PathBuf>,
    /// Threads of the simulation.
    #[arg(long, default_value_t = 2)]
    threads: usize,
}

pub(super) fn simulate(args: SimulateArgs) -> Result<()> {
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
