//! Keeps a pool's other workers polling for work through a step, instead
//! of letting rayon put them to sleep between its parallel sections.
//!
//! A step's sections are separated by short serial stretches (the
//! sub-step count, the list test, the report). Each is long enough for
//! rayon to put an idle worker to sleep (about 32 rounds of
//! `sched_yield`), so every section began with a futex wake of the other
//! worker, and waited for it. A poller is a job that runs on a worker and
//! executes the pool's pending jobs as they appear (`rayon::yield_now`),
//! until the step ends.
//!
//! A poller waits by spinning, not by yielding the CPU (`sched_yield`) at
//! every round as it first did: each yield could hand its core to any other
//! runnable process for a whole time slice, and with a low-priority compile
//! beside it a two-thread step then waited for its poller at every section
//! (docs/realtime.md, "Pollers that spin", has the runs). It yields only where spinning
//! would hold up the step: on the op thread's CPU (a woken worker is often
//! placed there), or once a wait without work has lasted `SPIN_BUDGET`.
//!
//! Safety against deadlock: a poller never starts inside the step's work.
//! A worker that met its poller while it waited inside one of the step's
//! sections would poll, nested, with that section unfinished below it on
//! its stack, and the step would wait for that section forever. So the
//! pollers are spawned first, and the step's work starts only once every
//! one of them runs.

use std::sync::atomic::{AtomicBool, AtomicI32, AtomicUsize, Ordering};

/// Runs `op` on the current worker of a pool while the pool's other
/// workers poll for `op`'s jobs, and returns its result. Outside a pool,
/// or in a pool of one thread, it just runs `op`.
///
/// An idle poller spins, or yields the CPU where spinning would keep `op`
/// or other threads from it (`yields`); the workers go back to rayon's
/// sleep once `op` returns. Each call allocates rayon's broadcast job (one
/// `Arc`).
pub(crate) fn with_pollers<R>(op: impl FnOnce() -> R) -> R {
    with_counted_pollers(|_| op())
}

/// `with_pollers`, with `op` given the count of pollers running.
fn with_counted_pollers<R>(op: impl FnOnce(&AtomicUsize) -> R) -> R {
    let polling = AtomicUsize::new(0);
    let others = rayon::current_num_threads().saturating_sub(1);
    let Some(me) = rayon::current_thread_index() else {
        return op(&polling);
    };
    if others == 0 {
        return op(&polling);
    }
    let done = AtomicBool::new(false);
    // Where the op thread runs: a poller on the same CPU would keep it
    // from running, so that poller yields instead of spinning.
    let op_cpu = AtomicI32::new(this_cpu().unwrap_or(-1));
    /// Ends the polling however `op` returns (a panic included), so the
    /// scope never waits for a poller that waits for it.
    struct Done<'a>(&'a AtomicBool);
    impl Drop for Done<'_> {
        fn drop(&mut self) {
            self.0.store(true, Ordering::SeqCst);
        }
    }
    rayon::in_place_scope(|s| {
        let _done = Done(&done);
        s.spawn_broadcast(|_, ctx| {
            if ctx.index() == me {
                return;
            }
            polling.fetch_add(1, Ordering::SeqCst);
            let mut idle = Idle::new();
            while !done.load(Ordering::SeqCst) {
                idle.round(&op_cpu);
            }
            polling.fetch_sub(1, Ordering::SeqCst);
        });
        // Waking a worker may need this CPU: yield while it starts.
        while polling.load(Ordering::SeqCst) < others {
            if rayon::yield_now() != Some(rayon::Yield::Executed) {
                std::thread::yield_now();
            }
            op_cpu.store(this_cpu().unwrap_or(-1), Ordering::Relaxed);
        }
        op(&polling)
    })
}

/// Polling without work spins this long before it yields the CPU: some
/// serial stretches of a `dam_break` step outlast 50 µs (docs/realtime.md),
/// and a longer wait means the op thread is held up elsewhere.
const SPIN_BUDGET: std::time::Duration = std::time::Duration::from_micros(500);

/// The CPU this thread runs on now, if the platform says.
fn this_cpu() -> Option<i32> {
    #[cfg(target_os = "linux")]
    {
        // SAFETY: sched_getcpu takes no arguments and only reads.
        let c = unsafe { libc::sched_getcpu() };
        (c >= 0).then_some(c)
    }
    #[cfg(not(target_os = "linux"))]
    {
        None
    }
}

/// A poller's wait: spins while the wait is short, yields once it is long.
struct Idle {
    since: Option<std::time::Instant>,
    rounds: u32,
    yielding: bool,
}

impl Idle {
    fn new() -> Idle {
        Idle {
            since: None,
            rounds: 0,
            yielding: false,
        }
    }

    /// One round of polling: a pending job of the pool; else a spin, or,
    /// once `SPIN_BUDGET` has passed without a job, the CPU to whoever
    /// wants it.
    fn round(&mut self, op_cpu: &AtomicI32) {
        if rayon::yield_now() == Some(rayon::Yield::Executed) {
            *self = Idle::new();
            return;
        }
        if self.yielding {
            std::thread::yield_now();
            return;
        }
        // The clock is read every 32 rounds: a round is well under 1 µs.
        self.rounds = self.rounds.wrapping_add(1);
        if self.rounds % 32 == 1 {
            let since = *self.since.get_or_insert_with(std::time::Instant::now);
            self.yielding = yields(since.elapsed(), this_cpu(), op_cpu.load(Ordering::Relaxed));
        }
        std::hint::spin_loop();
    }
}

/// Whether a poller that has waited `waited` without work, on CPU `mine`,
/// yields instead of spinning, with the op thread last seen on `op_cpu`:
/// on the op thread's CPU spinning would keep the op thread from running;
/// past the budget the wait is not a short serial stretch; with the CPU
/// unknown it cannot tell, and yields as rayon does.
fn yields(waited: std::time::Duration, mine: Option<i32>, op_cpu: i32) -> bool {
    waited > SPIN_BUDGET || mine.is_none_or(|c| c == op_cpu)
}

#[cfg(test)]
mod tests {
    use super::*;
    use rayon::prelude::*;
    use std::time::Duration;

    fn pool(n: usize) -> rayon::ThreadPool {
        rayon::ThreadPoolBuilder::new()
            .num_threads(n)
            .build()
            .unwrap()
    }

    /// Runs `f` on a thread of its own and fails if it has not finished
    /// within 60 s: a deadlock fails the test instead of hanging it.
    fn within_a_minute(f: impl FnOnce() + Send + 'static) {
        let (tx, rx) = std::sync::mpsc::channel();
        std::thread::spawn(move || {
            f();
            tx.send(()).unwrap();
        });
        match rx.recv_timeout(Duration::from_secs(60)) {
            Ok(()) => {}
            Err(std::sync::mpsc::RecvTimeoutError::Timeout) => panic!("deadlocked"),
            Err(e) => panic!("the test thread failed: {e}"),
        }
    }

    /// Step after step, every other worker polls while `op` runs and none
    /// after it; the sections inside finish (the deadlock this module
    /// guards against shows as a timeout here) with the sequential sums.
    /// The steps come from outside the pool, as `Solver::step` is called.
    #[test]
    fn every_other_worker_polls_through_op_and_its_sections_finish() {
        within_a_minute(|| {
            let pool = pool(3);
            let want: u64 = (0..10_000u64).map(|i| i * i).sum();
            for _ in 0..300 {
                let (got, polling) = pool.install(|| {
                    with_counted_pollers(|p| {
                        let polling = p.load(Ordering::SeqCst);
                        let a: u64 = (0..10_000u64).into_par_iter().map(|i| i * i).sum();
                        let b: u64 = (0..10_000u32)
                            .into_par_iter()
                            .with_max_len(64)
                            .map(|i| u64::from(i) * u64::from(i))
                            .sum();
                        assert_eq!(a, b);
                        (a, polling)
                    })
                });
                assert_eq!(got, want);
                assert_eq!(polling, 2, "the two other workers poll");
            }
        });
    }

    /// A panic inside `op` reaches the caller instead of leaving the scope
    /// waiting for a poller that waits for `op`.
    #[test]
    fn a_panicking_op_releases_the_pollers() {
        within_a_minute(|| {
            let pool = pool(2);
            let polling = std::sync::Arc::new(AtomicUsize::new(usize::MAX));
            let seen = polling.clone();
            let r = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| {
                pool.install(|| {
                    with_counted_pollers(|p| {
                        seen.store(p.load(Ordering::SeqCst), Ordering::SeqCst);
                        panic!("step failed")
                    })
                })
            }));
            assert!(r.is_err());
            assert_eq!(polling.load(Ordering::SeqCst), 1, "the other worker polled");
        });
    }

    /// A poller spins only while it waits briefly on a CPU of its own.
    #[test]
    fn a_poller_yields_on_the_op_threads_cpu_after_the_budget_or_blind() {
        let short = SPIN_BUDGET / 10;
        assert!(!yields(short, Some(1), 0), "own CPU, short wait: spin");
        assert!(yields(short, Some(0), 0), "the op thread's CPU: yield");
        assert!(
            yields(SPIN_BUDGET * 2, Some(1), 0),
            "past the budget: yield"
        );
        assert!(yields(short, None, 0), "CPU unknown: yield");
        assert!(yields(short, Some(1), 1), "the op thread moved here: yield");
    }

    /// A poller on the op thread's CPU yields from its first round: a
    /// woken worker often lands there, and one that spun its budget there
    /// first made the calibration's 864-particle steps 0.5 ms dearer.
    #[cfg(target_os = "linux")]
    #[test]
    fn a_poller_on_the_op_threads_cpu_yields_from_its_first_round() {
        let here = this_cpu().expect("sched_getcpu works on Linux");
        let op = AtomicI32::new(here);
        let mut idle = Idle::new();
        // Outside a pool rayon::yield_now executes nothing; the first round
        // makes the check.
        idle.round(&op);
        // The thread may have moved between the two reads; then its CPU
        // differs and it spins, which is also right.
        if this_cpu() == Some(here) {
            assert!(idle.yielding);
        }
    }

    /// Outside a pool, and in a pool of one, `op` runs directly.
    #[test]
    fn alone_op_just_runs() {
        assert_eq!(with_counted_pollers(|p| p.load(Ordering::SeqCst)), 0);
        assert_eq!(
            pool(1).install(|| with_counted_pollers(|p| p.load(Ordering::SeqCst))),
            0
        );
    }
}
