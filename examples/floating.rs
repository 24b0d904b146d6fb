//! The force on upright tools crossing the free surface of a resting
//! column, against Archimedes for the volume below the measured surface
//! (issue 16, "a half-submerged tool"): a 0.6 × 0.6 m box with a 0.3 m
//! column, averaged over 1 s after 2 s of settling. Prints one row per
//! case: the surface away from the tool minus its centre, the submerged
//! fraction V_below / V, vertical force / ρ0·g·V_below, the surface offset
//! (weighed volume − V_below) / (waterplane area · dx), the force's standard
//! deviation over the steps, and, from the second depth of a shape and
//! spacing on, the stiffness between consecutive depths ΔF / (ρ0·g·ΔV_below)
//! (what a user pressing the tool into the surface feels; Archimedes: 1).
//!
//! `cargo run --release --example floating [-- --dx 0.03,0.02
//!  --depth 0.03,0,-0.03 --shape sphere,box,cylinder,capsule --settle 2
//!  --average 1 --inset 0.25]`
//!
//! (`--inset` is `solver.tool_inset` in spacings; 0 samples the tools on
//! their surface, as before issue 16.)
//!
//! (`--depth` is the centre's depth below the initial surface; negative:
//! above it.)

mod common;
use adaptive_sph::experiments::forces::{floating_force, SubmergedCase};
use clap::CommandFactory;
use clap::Parser;
use common::CaseArgs;

/// The force on upright tools crossing the free surface against Archimedes for the volume below it (issue 16).
#[derive(Parser)]
#[command(name = "floating")]
struct Args {
    #[command(flatten)]
    case: CaseArgs,
    /// Depths of the tool's centre below the initial surface [m] (negative:
    /// above it), comma-separated.
    #[arg(
        long = "depth",
        value_delimiter = ',',
        default_value = "0.03,0,-0.03",
        allow_negative_numbers = true
    )]
    depths: Vec<f64>,
}

fn main() {
    let Args { case: args, depths } = Args::parse();
    // `floating_force` weighs upright tools only.
    if let Some(t) = args
        .shapes
        .iter()
        .find(|t| t.orientation != [0.0, 0.0, 0.0, 1.0])
    {
        Args::command()
            .error(
                clap::error::ErrorKind::ValueValidation,
                format!(
                    "`{}` is not upright: the floating case weighs upright tools",
                    t.name
                ),
            )
            .exit();
    }
    println!(
        "{:10} {:>6} {:>7} {:>8} {:>7} {:>10} {:>8} {:>8} {:>10} {:>6} {:>7}",
        "shape",
        "dx",
        "depth",
        "level-c",
        "V_b/V",
        "Fz/ρgV_b",
        "offset",
        "σFz",
        "ΔF/ρgΔV_b",
        "n",
        "wall_s"
    );
    for tool in &args.shapes {
        for &dx in &args.dxs {
            let mut last: Option<(f64, f64)> = None;
            for &depth in &depths {
                let mut case = SubmergedCase::floating(tool.shape, dx, depth);
                args.apply(&mut case);
                let r = floating_force(&case);
                let v = adaptive_sph::experiments::forces::shape_volume(&case.shape);
                let below = r.submerged_fraction * v;
                let stiffness = last
                    .map(|(w, b)| format!("{:.3}", (r.weighed_volume - w) / (below - b)))
                    .unwrap_or_else(|| "-".into());
                last = Some((r.weighed_volume, below));
                println!(
                    "{:10} {:>6.3} {:>7.3} {:>8.4} {:>7.3} {:>10.3} {:>8.3} {:>8.3} {:>10} {:>6} {:>7.1}",
                    tool.name,
                    dx,
                    depth,
                    r.level_above_centre,
                    r.submerged_fraction,
                    r.vertical,
                    r.surface_offset_spacings,
                    r.noise,
                    stiffness,
                    r.particles,
                    r.wall_s
                );
            }
        }
    }
}
