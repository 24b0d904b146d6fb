//! Criterion micro-benchmarks of the solver step (`cargo bench --bench solver`).
//! The end-to-end figures with phases and memory come from `sph bench`.

use adaptive_sph::{Scene, Solver};
use criterion::{criterion_group, criterion_main, Criterion, Throughput};

fn warmed(scene: &str, threads: usize, steps: usize) -> Solver {
    let mut sc = Scene::builtin(scene).expect("built-in scene");
    sc.solver.threads = threads;
    let mut s = Solver::new(&sc).expect("valid scene");
    for _ in 0..steps {
        s.step().expect("step");
    }
    s
}

fn step(c: &mut Criterion) {
    let mut g = c.benchmark_group("step");
    g.sample_size(30);
    for scene in ["dam_break", "dam_break_27k"] {
        for threads in [1, 2] {
            let mut s = warmed(scene, threads, 50);
            g.throughput(Throughput::Elements(s.fluid().len() as u64));
            g.bench_function(format!("{scene}/threads={threads}"), |b| {
                b.iter(|| s.step().expect("step"));
            });
        }
    }
    g.finish();
}

fn density_only(c: &mut Criterion) {
    let mut s = warmed("dam_break", 1, 50);
    c.bench_function("compute_density_only/dam_break/threads=1", |b| {
        b.iter(|| s.compute_density_only())
    });
}

criterion_group!(benches, step, density_only);
criterion_main!(benches);
