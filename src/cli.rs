//! Subcommands of `campaign`, mapped onto library calls. Errors a user can
//! fix (bad input) exit with code 2, failures of a run with code 1.

use std::process::ExitCode;

use std::io::{BufWriter, Write};
use std::path::PathBuf;

use anyhow::{Context, Result};
use clap::{Args, Parser, Subcommand};
use serde_json::json;

use crate::dem::scene_file::{SceneError, SceneSpec};
use crate::dem::shape::{PAPER_DIAMETER, ShapeTemplate, critical_sphericity};
use crate::geometry::ShapeKind;

/// DEM packings of spherocylinder clusters and campaigns of them.
#[derive(Debug, Parser)]
#[command(name = "campaign", version, about)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Debug, Subcommand)]
enum Command {
    /// Geometry and mass properties of one particle shape.
    Shape(ShapeArgs),
    /// Run a scene (JSON) and write its trajectory as JSON lines.
    Simulate(SimulateArgs),
}

#[derive(Debug, Args)]
struct SimulateArgs {
    /// Scene file (JSON; see README).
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
    /// Sphericity Ψ of the union of the arms.
    #[arg(
        long,
        conflicts_with = "aspect_ratio",
        required_unless_present = "aspect_ratio"
    )]
    psi: Option<f64>,
    /// Tip-to-tip arm length over element diameter, L/d.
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
    let cli = Cli::parse();
    match dispatch(cli) {
        Ok(()) => ExitCode::SUCCESS,
        Err(err) => {
            eprintln!("error: {err:#}");
            if err.chain().any(|cause| cause.is::<UsageError>()) {
                ExitCode::from(2)
            } else {
                ExitCode::from(1)
            }
        }
    }
}

fn dispatch(cli: Cli) -> Result<()> {
    match cli.command {
        Command::Shape(args) => shape(args),
        Command::Simulate(args) => simulate(args),
    }
}

fn usage(err: impl std::fmt::Display) -> anyhow::Error {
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
    if args.threads == 0 {
        return Err(usage("--threads must be at least 1"));
    }
    let text = std::fs::read_to_string(&args.scene)
        .map_err(|e| usage(format!("cannot read scene {}: {e}", args.scene.display())))?;
    let scene =
        SceneSpec::from_json(&text).map_err(|e| usage(format!("{}: {e}", args.scene.display())))?;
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
