//! How many fluid particles the container's faces and the tools put back
//! per step, before and after a cut of the count: a built-in scene at its
//! authored count (adaptation off) for `--settle` seconds, then a
//! transition over T_b to `--ratio` times the count and `--after` seconds
//! more. Prints the particles put back per step (walls, tools) in the
//! settle's last second, during the transition and in the time after
//! (in brackets: the share of the particles left on a face that are
//! vanishing ones, mass target 0),
//! and the pressure forces' packing ratio (`Solver::packing_ratio`)
//! before the cut and at the end.
//!
//! `cargo run --release --example cut_clamps [-- --scene hydrostatic
//!  --ratio 0.5,0.25 --settle 3 --after 3]`

use adaptive_sph::adapt::simulation::Simulation;
use adaptive_sph::Scene;
use clap::Parser;

#[derive(Parser)]
struct Args {
    /// Built-in scene name or YAML path.
    #[arg(long, default_value = "hydrostatic")]
    scene: String,
    /// Counts to cut to, as fractions of the authored one, comma-separated
    /// (each a fresh run).
    #[arg(long, value_delimiter = ',', default_value = "0.5,0.25")]
    ratio: Vec<f64>,
    /// Settling before the cut [s].
    #[arg(long, default_value_t = 3.0)]
    settle: f64,
    /// Time after the transition [s].
    #[arg(long, default_value_t = 3.0)]
    after: f64,
}

/// Steps `secs` and returns the mean (walls, tools) put back per step,
/// and the share of the particles on a container face at a step's end
/// (where the clamp leaves them) that are vanishing (mass target 0).
fn put_back(sim: &mut Simulation, secs: f64) -> (f64, f64, f64) {
    let dt = sim.solver().params().dt;
    let n = ((secs / dt).round() as usize).max(1);
    let (mut w, mut t, mut on_face, mut vanishing) = (0usize, 0usize, 0usize, 0usize);
    for _ in 0..n {
        let r = sim.step().expect("stable").step;
        w += r.wall_clamps;
        t += r.tool_clamps;
        let s = sim.solver();
        let (lo, hi) = s.container();
        let f = s.fluid();
        for (x, &m) in f.pos.iter().zip(&f.mass_target) {
            if (0..3).any(|a| x[a] == lo[a] || x[a] == hi[a]) {
                on_face += 1;
                vanishing += (m == 0.0) as usize;
            }
        }
    }
    let share = vanishing as f64 / on_face.max(1) as f64;
    (w as f64 / n as f64, t as f64 / n as f64, share)
}

fn main() {
    let a = Args::parse();
    let mut scene = Scene::load(&a.scene).expect("a scene");
    scene.adaptation.enabled = false;
    scene.adaptation.calibrate = false;
    println!(
        "{:12} {:>6} {:>6} {:>6} {:>20} {:>20} {:>20} {:>8} {:>8}",
        "scene", "ratio", "n0", "n", "before w/t", "during w/t", "after w/t", "K before", "K after"
    );
    for &ratio in &a.ratio {
        let mut sim = Simulation::new(&scene).expect("a valid scene");
        let n0 = sim.solver().fluid().len();
        let tb = sim.adapt_params().transition_time;
        put_back(&mut sim, (a.settle - 1.0).max(0.0));
        let before = put_back(&mut sim, a.settle.min(1.0));
        let k_before = sim.solver().packing_ratio();
        sim.request_count(((n0 as f64) * ratio).round() as usize)
            .expect("a count in range");
        let during = put_back(&mut sim, tb);
        let after = put_back(&mut sim, a.after);
        let f = |(w, t, v): (f64, f64, f64)| format!("{w:.1}/{t:.1} ({:.0} %)", 100.0 * v);
        println!(
            "{:12} {:6.2} {:6} {:6} {:>20} {:>20} {:>20} {:8.4} {:8.4}",
            scene.name,
            ratio,
            n0,
            sim.solver().fluid().len(),
            f(before),
            f(during),
            f(after),
            k_before,
            sim.solver().packing_ratio()
        );
    }
}
