//! `campaign shape`: geometry and mass properties of one particle shape, as
//! a table or JSON.

use anyhow::Result;
use clap::Args;
use serde_json::json;

use super::usage;
use crate::dem::shape::{PAPER_DIAMETER, ShapeTemplate, critical_sphericity};
use crate::geometry::ShapeKind;

#[derive(Debug, Args)]
pub(super) struct ShapeArgs {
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

pub(super) fn shape(args: ShapeArgs) -> Result<()> {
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
