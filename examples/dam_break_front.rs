//! The `dam_break_tall` front against each reference point, under three
//! definitions of "the front" (docs/forces.md, "What the dam-break front
//! measures"):
//!
//! * `p99.5`: the 99.5th percentile of x over all particles + dx/2 (the
//!   front the dam-break check of `sph validate` reads);
//! * `edge`: the leading edge of the fluid that is connected to the
//!   column, the largest x reached before the first gap of at least h in
//!   the particles' sorted x (a detached splash ahead of the edge is not
//!   the front), + dx/2;
//! * `max`: the largest x of any particle + dx/2.
//!
//! `cargo run --release --example dam_break_front [-- T_END [SCENE]]`
//! (default 3 and `dam_break_tall`; SCENE may be a YAML file)

use adaptive_sph::experiments::validate;
use adaptive_sph::{Scene, Solver};

#[derive(clap::Parser)]
struct Args {
    /// End of the run, T = t·√(2g/L) [-].
    #[arg(default_value_t = 3.0)]
    t_end: f64,
    /// Built-in scene or YAML file.
    #[arg(default_value = "dam_break_tall")]
    scene: String,
}

fn main() {
    let Args { t_end, scene: name } = clap::Parser::parse();
    let scene = Scene::load(&name).expect("a scene");
    let dx = scene.fluid.spacing;
    let b = &scene.fluid.blocks[0];
    let (l, x0) = (b.max[0] - b.min[0], b.min[0]);
    let mut s = Solver::new(&scene).expect("valid");
    let tscale = (2.0 * s.gravity().norm() / l).sqrt();
    let mut curves: [Vec<(f64, f64)>; 3] = [vec![(0.0, 1.0)], vec![(0.0, 1.0)], vec![(0.0, 1.0)]];
    let sample_dt = 0.05 / tscale;
    let mut next = sample_dt;
    while s.time() * tscale < t_end {
        s.step().expect("finite");
        if s.time() >= next - 1e-12 {
            next += sample_dt;
            let mut xs: Vec<f64> = s.fluid().pos.iter().map(|p| p.x - x0).collect();
            xs.sort_by(f64::total_cmp);
            let fronts = [
                validate::percentile_front(&xs, dx),
                validate::connected_front(&xs, dx, s.h()),
                xs[xs.len() - 1] + 0.5 * dx,
            ];
            let t = s.time() * tscale;
            for (c, f) in curves.iter_mut().zip(fronts) {
                c.push((t, f / l));
            }
        }
    }
    println!(
        "{:>26} {:>6} {:>6} {:>8} {:>8} {:>8}",
        "source", "T", "Z", "p99.5_%", "edge_%", "max_%"
    );
    for (src, t, z) in validate::dam_break_reference() {
        if t <= 0.0 || t > t_end {
            continue;
        }
        let e: Vec<f64> = curves
            .iter()
            .map(|c| 100.0 * (validate::interp(c, t) - z) / z)
            .collect();
        println!(
            "{src:>26} {t:6.3} {z:6.3} {:+8.2} {:+8.2} {:+8.2}",
            e[0], e[1], e[2]
        );
    }
    for (name, c) in ["p99.5", "edge", "max"].iter().zip(&curves) {
        let (worst, n) = validate::front_error(c, t_end);
        println!("{name}: worst {:.2} % over {n} points", 100.0 * worst);
    }
}
