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
//! Safety against deadlock: a poller never starts inside the step's work.
//! A worker that met its poller while it waited inside one of the step's
//! sections would poll, nested, with that section unfinished below it on
//! its stack, and the step would wait for that section forever. So the
//! pollers are spawned first, and the step's work starts only once every
//! one of them runs.

use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};

/// Runs `op` on the current worker of a pool while the pool's other
/// workers poll for `op`'s jobs, and returns its result. Outside a pool,
/// or in a pool of one thread, it just runs `op`.
///
/// An idle poller yields the CPU (`sched_yield`) at every round, so other
/// runnable threads can run; the workers go back to rayon's sleep once
/// `op` returns. Each call allocates rayon's broadcast job (one `Arc`).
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
            while !done.load(Ordering::SeqCst) {
                idle();
            }
            polling.fetch_sub(1, Ordering::SeqCst);
        });
        while polling.load(Ordering::SeqCst) < others {
            idle();
        }
        op(&polling)
    })
}

/// One round of polling: a pending job of the pool, or else the CPU to
/// whoever wants it.
fn idle() {
    if rayon::yield_now() != Some(rayon::Yield::Executed) {
        std::thread::yield_now();
    }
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
