//! The static force on still tools submerged in a resting column, against
//! Archimedes (issue 16): every tool shape, at the given spacings and
//! depths, in a 0.4 × 0.4 m box with a 0.6 m column, averaged over 1 s
//! after 2 s of settling. Prints one row per case: vertical force / ρ0·g·V,
//! its standard deviation over the steps of the average (the force noise)
//! and over 10-ms block means (after a 100 Hz low-pass),
//! horizontal force / ρ0·g·V, |torque about the centre of buoyancy| /
//! (ρ0·g·V·L), the effective radius excess in spacings, the weight of
//! the fluid inside the tool's boundary layer / (ρ0·g·V), and the cost.
//!
//! `cargo run --release --example buoyancy [-- --dx 0.03,0.02 --depth 0.3,0.15
//!  --shape sphere,box,cylinder,capsule --settle 2 --average 1 --inset 0.25
//!  --ratio 1]`
//!
//! (`--ratio r` ≠ 1: after settling, a transition over T_b to r times the
//! count, then `--settle` more seconds before the average: the force after
//! the adaptive count moved h by r^(−1/3), with the tools still sampled for
//! the first spacing; `--ratio 0.7:1` a cut to 0.7, then back to 1, each
//! followed by `--settle`; a comma separates cases.)
//!
//! (`--inset` is `solver.tool_inset` in spacings; 0 samples the tools on
//! their surface, as before issue 16.)

mod common;
use adaptive_sph::experiments::forces::{
    submerged_force, submerged_force_after_transition, SubmergedCase,
};
use clap::Parser;
use common::CaseArgs;

/// The static force on still submerged tools against Archimedes (issue 16).
#[derive(Parser)]
#[command(name = "buoyancy")]
struct Args {
    #[command(flatten)]
    case: CaseArgs,
    /// Depths of the tool's centre below the surface [m], comma-separated.
    #[arg(long = "depth", value_delimiter = ',', default_value = "0.3,0.15")]
    depths: Vec<f64>,
    /// Count ratios, comma-separated cases, each a ':'-separated sequence
    /// (0.7:1 = a cut to 0.7 of the count, then back).
    #[arg(long = "ratio", value_delimiter = ',', default_value = "1", value_parser = ratio_sequence)]
    ratios: Vec<Ratios>,
}

/// One case's sequence of count ratios.
#[derive(Clone)]
struct Ratios(Vec<f64>);

fn ratio_sequence(s: &str) -> Result<Ratios, String> {
    s.split(':')
        .map(|x| x.parse().map_err(|e| format!("{x:?}: {e}")))
        .collect::<Result<_, _>>()
        .map(Ratios)
}

fn main() {
    let Args {
        case: args,
        depths,
        ratios,
    } = Args::parse();
    println!(
        "{:15} {:>6} {:>6} {:>8} {:>9} {:>9} {:>9} {:>9} {:>9} {:>8} {:>8} {:>7} {:>7}",
        "shape",
        "dx",
        "depth",
        "ratio",
        "Fz/ρgV",
        "σFz/ρgV",
        "σ10ms",
        "Fxy/ρgV",
        "τ/ρgVL",
        "excess",
        "inside",
        "n",
        "wall_s"
    );
    for tool in &args.shapes {
        for &dx in &args.dxs {
            for &depth in &depths {
                let mut case = SubmergedCase::issue16(tool.shape, dx, depth);
                case.orientation = tool.orientation;
                args.apply(&mut case);
                for Ratios(seq) in &ratios {
                    let r = if seq.iter().all(|&x| x == 1.0) {
                        submerged_force(&case)
                    } else {
                        submerged_force_after_transition(&case, seq)
                    };
                    let ratio = seq
                        .iter()
                        .map(|x| x.to_string())
                        .collect::<Vec<_>>()
                        .join(":");
                    println!(
                    "{:15} {:6.3} {:6.3} {:>8} {:9.4} {:9.4} {:9.4} {:9.4} {:9.4} {:8.3} {:8.4} {:7} {:7.1}",
                    tool.name,
                    dx,
                    depth,
                    ratio,
                    r.vertical,
                    r.noise,
                    r.noise_10ms,
                    r.horizontal,
                    r.torque,
                    r.excess_spacings,
                    r.inside_weight,
                    r.particles,
                    r.wall_s
                );
                }
            }
        }
    }
}
