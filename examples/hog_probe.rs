//! The node's simulation thread, without DDS, beside a busy thread: the
//! count, the transition's progress, the real-time factor and the
//! controller's filtered compute time every 0.5 s. Default scene, one solver
//! thread, budget 0.5, decision period 0.25 s, filter 0.1 s, T_b 0.3 s while
//! the count first settles and T_b from the command line after that; the
//! busy thread starts at `hog_at` seconds. Pin the process to one core so
//! the busy thread shares it:
//! `taskset -c 1 cargo run --release --example hog_probe -- [hog_at=8] [T_b=2]`
use adaptive_sph::live::params::NodeParams;
use adaptive_sph::live::sim_thread::{build_engine, spawn, Command, Shared};
use adaptive_sph::Scene;
use clap::Parser;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::time::{Duration, Instant};

#[derive(Parser)]
struct Args {
    /// When the busy thread starts [s].
    #[arg(default_value_t = 8.0)]
    hog_at: f64,
    /// Transition time T_b [s].
    #[arg(default_value_t = 2.0)]
    tb: f64,
}

fn main() {
    let Args { hog_at, tb } = Args::parse();
    let scene = Scene::load("default").expect("built-in scene");
    let mut p = NodeParams::from_scene(&scene, "default");
    p.solver.threads = 1;
    p.adapt.enabled = true;
    p.adapt.budget = 0.5;
    p.adapt.transition_time = 0.3;
    p.adapt.decision_period = 0.25;
    p.adapt.filter_time = 0.1;
    let engine = build_engine(&scene, &p).expect("valid scene");
    let shared = Arc::new(Shared::default());
    let (tx, rx) = std::sync::mpsc::channel();
    let sim = spawn(scene, p.clone(), engine, shared.clone(), rx).expect("a thread");
    let t0 = Instant::now();
    let stop = Arc::new(AtomicBool::new(false));
    let (mut hog, mut tb_set, mut last) = (None, false, (0.0f64, 0.0f64));
    while t0.elapsed().as_secs_f64() < hog_at + 25.0 {
        std::thread::sleep(Duration::from_millis(500));
        let t = t0.elapsed().as_secs_f64();
        let st = shared.status.lock().expect("status").clone();
        if !tb_set && t > hog_at - 3.0 {
            let mut q = p.clone();
            q.adapt.transition_time = tb;
            tx.send(Command::Params(Box::new(q))).expect("sim thread");
            tb_set = true;
        }
        if hog.is_none() && t >= hog_at {
            let s = stop.clone();
            hog = Some(std::thread::spawn(move || {
                let mut x = 0u64;
                while !s.load(Ordering::Relaxed) {
                    x = std::hint::black_box(x.wrapping_mul(6364136223846793005).wrapping_add(1));
                }
            }));
            println!("--- busy thread on at {t:.2} s");
        }
        let rtf = (st.sim_time - last.1) / (t - last.0);
        last = (t, st.sim_time);
        println!(
            "t={t:6.2} sim={:6.2} n={} ->{} s={:.2} rtf={rtf:.2} filtered={:.2} ms",
            st.sim_time,
            st.report.step.particles,
            st.report.target_particles,
            st.report.transition_progress,
            st.report.compute_time_s * 1e3,
        );
    }
    stop.store(true, Ordering::Relaxed);
    shared.stop.store(true, Ordering::SeqCst);
    sim.join().expect("sim thread");
    if let Some(h) = hog {
        h.join().expect("busy thread");
    }
}
