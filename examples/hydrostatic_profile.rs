//! The `hydrostatic` scene's pressure profile (`validate::hydrostatic_profile_scene`:
//! 12 planes of 3 × 3 points from 0.15 of the depth to one kernel radius
//! above the floor) at a given stiffness β, against ρ0·g·depth and against
//! the compressed column's own reference dp/dz = ρ(p)·g with the Tait
//! density ρ(p) = ρ0·(1 + p/β)^(1/γ), and against the weight of the fluid above
//! each plane per unit floor area (`validate::weight_above`); and the slope of a straight-line fit
//! of pressure against depth, over ρ0·g (docs/forces.md).
//!
//! `cargo run --release --example hydrostatic_profile [-- BETA_PA]
//! [--pressure-gain lattice|local] [--settle S] [--average A] [--grid K]
//! [--perturb J] [--shift S] [--spacing DX]`: by default the scene's β (50000 Pa),
//! gain and spacing, and `sph validate`'s measure (2 s, 0.5 s, 3 × 3
//! points per plane). `--perturb J` multiplies β by 1 + J·1e-12: a change
//! of the bits and of nothing else, to see how much of a figure is the
//! packing's chaos (docs/forces.md). `--shift S` moves the lattice by
//! (S, 2S, 0) m, off the container's symmetries (docs/performance.md,
//! "Eighth pass").

use adaptive_sph::experiments::validate::{self, ColumnMeasure};
use adaptive_sph::params::PressureGain;
use adaptive_sph::Scene;

#[derive(clap::Parser)]
struct Args {
    /// Stiffness β [Pa] (default: the scene's).
    beta: Option<f64>,
    /// `solver.pressure_gain`: `lattice`, `local` or `packing` (default: the scene's).
    #[arg(long, value_parser = parse_gain)]
    pressure_gain: Option<PressureGain>,
    /// Settling time before the average [s].
    #[arg(long, default_value_t = ColumnMeasure::default().settle)]
    settle: f64,
    /// Averaging time [s] (50 samples).
    #[arg(long, default_value_t = ColumnMeasure::default().average)]
    average: f64,
    /// Points per side of each plane's grid.
    #[arg(long, default_value_t = ColumnMeasure::default().grid)]
    grid: usize,
    /// β × (1 + J·1e-12).
    #[arg(long, default_value_t = 0)]
    perturb: i32,
    /// Moves the blocks' lower corner, and so the lattice, by (S, 2S, 0)
    /// m: off the container's mirror planes and its x/y swap, by far less
    /// than a spacing (the particle count stays).
    #[arg(long, default_value_t = 0.0)]
    shift: f64,
    /// The fluid's spacing [m] (default: the scene's 0.04; h stays 2
    /// spacings).
    #[arg(long)]
    spacing: Option<f64>,
}

fn parse_gain(s: &str) -> Result<PressureGain, String> {
    match s {
        "lattice" => Ok(PressureGain::Lattice),
        "local" => Ok(PressureGain::Local),
        "packing" => Ok(PressureGain::Packing),
        _ => Err(format!("{s:?}: expected lattice, local or packing")),
    }
}

fn main() {
    let mut scene = Scene::builtin("hydrostatic").expect("built-in");
    let args = <Args as clap::Parser>::parse();
    if let Some(b) = args.beta {
        scene.solver.stiffness = b;
    }
    if let Some(g) = args.pressure_gain {
        scene.solver.pressure_gain = g;
    }
    adaptive_sph::experiments::perturb_bits(&mut scene, args.perturb);
    for b in &mut scene.fluid.blocks {
        for (a, d) in [(0, args.shift), (1, 2.0 * args.shift)] {
            b.min[a] += d;
        }
    }
    if let Some(dx) = args.spacing {
        scene.fluid.spacing = dx;
    }
    let t0 = std::time::Instant::now();
    let measure = ColumnMeasure {
        settle: args.settle,
        average: args.average,
        grid: args.grid,
    };
    let c = validate::hydrostatic_column_with(&scene, measure);
    let r = c.profile;
    let (beta, gamma) = (scene.solver.stiffness, scene.solver.exponent);
    let (rho0, g) = (scene.solver.rest_density, 9.81);
    println!(
        "{:>8} {:>10} {:>10} {:>9} {:>14} {:>12}",
        "depth_m", "p_Pa", "rho0gd_Pa", "err_%", "vs_tait_ref_%", "vs_weight_%"
    );
    for (k, &(d, m, reference)) in r.probes.iter().enumerate() {
        // dp/dz = ρ(p)·g integrated from the surface (1000 Euler steps).
        let (n, mut p) = (1000, 0.0);
        for _ in 0..n {
            p += rho0 * (1.0 + p / beta).powf(1.0 / gamma) * g * d / n as f64;
        }
        let w = r.weight[k];
        println!(
            "{d:8.3} {m:10.1} {reference:10.1} {:+9.2} {:+14.2} {:+12.2}",
            100.0 * (m - reference) / reference,
            100.0 * (m - p) / p,
            100.0 * (m - w) / w
        );
    }
    let slope = r.fitted_gradient();
    println!(
        "beta {beta} Pa: worst {:.2} %, fitted dp/dz / (rho0 g) {:.4}; the axis probes' worst {:.2} %; {:.1} s",
        100.0 * r.worst_rel,
        slope / (rho0 * g),
        100.0 * c.probes.worst_rel,
        t0.elapsed().as_secs_f64()
    );
}
