//! Allocation inside a step (issue 19): a counting global allocator
//! counts every allocation and reallocation, from any thread, while a test
//! has it armed. The steps run inside the solver's pool, as the node's
//! loop runs them (`sim_thread`): a step called from outside a pool hands
//! itself to the pool through rayon's global queue, which allocates a block
//! every 63 hand-overs.
//!
//! What else may allocate, and is not counted here: a growth's new
//! particles, a transition's start and end, and a neighbour list that
//! outgrows its storage (it grows by a quarter, so a flow allocates rarely:
//! 1 in 200 `dam_break` steps measured).

use std::alloc::{GlobalAlloc, Layout, System};
use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};
use std::sync::Mutex;

use adaptive_sph::adapt::simulation::Simulation;
use adaptive_sph::solver::Solver;
use adaptive_sph::Scene;

struct Counting;

static ARMED: AtomicBool = AtomicBool::new(false);
static COUNT: AtomicUsize = AtomicUsize::new(0);
/// One armed test at a time: the count is global.
static ONE_AT_A_TIME: Mutex<()> = Mutex::new(());

fn note() {
    if ARMED.load(Ordering::Relaxed) {
        COUNT.fetch_add(1, Ordering::Relaxed);
    }
}

// SAFETY: every call is passed to the system allocator unchanged.
unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, l: Layout) -> *mut u8 {
        note();
        System.alloc(l)
    }
    unsafe fn alloc_zeroed(&self, l: Layout) -> *mut u8 {
        note();
        System.alloc_zeroed(l)
    }
    unsafe fn dealloc(&self, p: *mut u8, l: Layout) {
        System.dealloc(p, l)
    }
    unsafe fn realloc(&self, p: *mut u8, l: Layout, n: usize) -> *mut u8 {
        note();
        System.realloc(p, l, n)
    }
}

#[global_allocator]
static ALLOCATOR: Counting = Counting;

/// Allocations while `f` runs.
fn allocations(f: impl FnOnce()) -> usize {
    COUNT.store(0, Ordering::SeqCst);
    ARMED.store(true, Ordering::SeqCst);
    f();
    ARMED.store(false, Ordering::SeqCst);
    COUNT.load(Ordering::SeqCst)
}

fn scene(name: &str, threads: usize) -> Scene {
    let mut s = Scene::builtin(name).expect("built-in");
    s.solver.threads = threads;
    s
}

/// A resting column and the stirring tank, after 2000 steps, with 1, 2
/// and 3 threads (3: more than this machine's cores): 200 steps allocate
/// nothing with one thread, and with more exactly one allocation per step,
/// rayon's broadcast job that starts the pollers (`solver::pollers`: a
/// chain of `rayon::join`s instead allocated nothing, but made the default
/// scene's two-thread step 13 % dearer at the median of 8 alternating
/// runs). Regression (2026-12-22): each worker's list-build buffer was its
/// own thread-local, grown the first time that thread built a large
/// chunk, so steps long into a run allocated, a different number in every
/// run (2 and 5 in 200 steps with 3 threads, in 2 of 6 runs). The warm-up
/// was 1000 steps until 2026-12-24: once the tools' samples were weighed
/// by their area, the stirring tank's flow (its collapse still spreading
/// at 1 s) made a list outgrow its storage once in steps 1000–1200
/// (11 672 → 14 612 bytes, the growth by a quarter the header names); by
/// 2000 steps its lists have their size.
#[test]
fn steady_steps_allocate_only_the_pollers_job() {
    let _one = ONE_AT_A_TIME.lock().unwrap_or_else(|e| e.into_inner());
    for (name, threads) in [
        ("hydrostatic", 1),
        ("stirring", 1),
        ("hydrostatic", 2),
        ("stirring", 2),
        ("stirring", 3),
    ] {
        let mut s = Solver::new(&scene(name, threads)).expect("valid");
        s.pool().install(|| {
            for _ in 0..2000 {
                s.step().expect("stable");
            }
            let n = allocations(|| {
                for _ in 0..200 {
                    s.step().expect("stable");
                }
            });
            let pollers = if threads > 1 { 200 } else { 0 };
            assert_eq!(
                n, pollers,
                "{name}, {threads} threads: allocations in 200 steps"
            );
        });
    }
}

/// Regression (2026-12-22): while a transition ran, every step allocated a
/// grid for the tools' Akinci volumes (two allocations per step). The
/// stirring tank's simulation, its tool moving, 1.5 s in, a cut to 3/4 of
/// the count started: 200 steps inside the transition allocate only the
/// pollers' job, one per step.
/// (Started at 0.5 s, the same cut's 200 steps allocated 43 times, every
/// one list storage: the stirred flow's lists were still reaching their
/// size.)
#[test]
fn a_running_transition_allocates_only_the_pollers_job() {
    let _one = ONE_AT_A_TIME.lock().unwrap_or_else(|e| e.into_inner());
    let mut sc = scene("stirring", 2);
    // the count the scene authors, not this machine's calibration
    sc.adaptation.calibrate = false;
    // no controller: the one transition is the test's
    sc.adaptation.enabled = false;
    let n0 = Solver::new(&sc).expect("valid").fluid().len();
    let mut sim = Simulation::new(&sc).expect("valid");
    sim.solver().pool().install(|| {
        for _ in 0..1500 {
            sim.step().expect("stable");
        }
        sim.request_count(n0 * 3 / 4).expect("a count in range");
        for _ in 0..20 {
            sim.step().expect("stable");
        }
        let n = allocations(|| {
            for _ in 0..200 {
                sim.step().expect("stable");
            }
        });
        assert!(
            sim.transition().is_some(),
            "the 200 steps were inside the transition"
        );
        assert_eq!(n, 200, "allocations in 200 transition steps");
    });
}
