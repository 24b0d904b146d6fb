//! Drag on a submerged sphere moved at constant speed (issue 16), beside
//! the Schiller–Naumann curve: a sphere of radius 0.06 m at mid-depth of a
//! 0.4 m column in a 0.6 × 0.6 m box, dx 0.03 m, settled 1.5 s, then moved
//! 0.3 m along x; the force against the motion averaged over the middle
//! half of the travel. Prints, per speed: the force, C_D = 2F/(ρ0·U²·πR²),
//! Re = U·2R/ν with ν = α·h·c/10, Schiller–Naumann's C_D at that Re, their
//! ratio, the force's standard deviation over the steps / mean, and the
//! cost.
//!
//! `cargo run --release --example drag [-- --speed 0.05,0.1,0.2,0.4
//!  --alpha 0.1 --friction 0]`
//!
//! (`--alpha` is the fluid's artificial viscosity α, `--friction`
//! `solver.boundary_friction`, the α between fluid and tool particles.)

use adaptive_sph::experiments::forces::{drag_force, DragCase};
use clap::Parser;

#[derive(Parser)]
struct Args {
    /// Speeds of the sphere [m/s], comma-separated.
    #[arg(
        long = "speed",
        value_delimiter = ',',
        default_value = "0.05,0.1,0.2,0.4"
    )]
    speeds: Vec<f64>,
    /// The fluid's artificial viscosity α [-].
    #[arg(long, default_value_t = 0.1)]
    alpha: f64,
    /// `solver.boundary_friction`: α between fluid and tool particles [-].
    #[arg(long, default_value_t = 0.0)]
    friction: f64,
}

fn main() {
    let Args {
        speeds,
        alpha,
        friction,
    } = Args::parse();
    println!(
        "{:>6} {:>6} {:>6} {:>8} {:>8} {:>8} {:>8} {:>7} {:>6} {:>7}",
        "U", "alpha", "fric", "F [N]", "C_D", "Re", "C_D,SN", "ratio", "σ/F", "wall_s"
    );
    for &u in &speeds {
        let mut case = DragCase::new(u);
        case.alpha = alpha;
        case.friction = friction;
        let r = drag_force(&case);
        println!(
            "{:>6.3} {:>6.3} {:>6.3} {:>8.3} {:>8.2} {:>8.2} {:>8.2} {:>7.3} {:>6.2} {:>7.1}",
            u,
            alpha,
            friction,
            r.force,
            r.cd,
            r.re,
            r.cd_reference,
            r.cd / r.cd_reference,
            r.noise,
            r.wall_s
        );
    }
}
