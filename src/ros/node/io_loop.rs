//! The node's I/O loop: every 3 ms one pass forwards the simulation's and the haptic threads' messages to the log,
//! and publishes frames, diagnostics and the status line when they are due.
//! (Poses and wrenches do not wait for it: `haptic_io`.)

use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{mpsc, Mutex};
use std::time::{Duration, Instant};

use ros2_client::Node;

use super::super::pose::PoseCounters;
use super::super::services::ServiceStats;
use super::diagnostics::{self, LastSecond, NodeCounts};
use super::endpoints::Endpoints;
use super::haptic_io::{LogLine, PoseShared};
use crate::live::params::{NodeParams, ParamGate};
use crate::live::sim_thread::{Shared, Status};

/// What the loop works with; all made by `run_with_security`.
pub(super) struct Wiring<'a> {
    pub node: &'a Node,
    pub ep: &'a mut Endpoints,
    pub shared: &'a Shared,
    /// Lines from the service thread (sets, resets) to log here.
    pub log_rx: &'a mpsc::Receiver<LogLine>,
    pub current: &'a Mutex<NodeParams>,
    pub gate: &'a Mutex<ParamGate>,
    pub services: &'a ServiceStats,
    pub fqn: &'a str,
    /// What the pose threads count and hold.
    pub poses: &'a Mutex<PoseShared>,
    pub haptic_log: &'a mpsc::Receiver<LogLine>,
    pub status_line: bool,
}

/// Runs passes until `stop` is set.
pub(super) fn run(w: Wiring, stop: &AtomicBool) {
    let mut io = IoLoop::new(w);
    while !stop.load(Ordering::SeqCst) {
        io.pass();
        std::thread::sleep(Duration::from_millis(3));
    }
}

struct IoLoop<'a> {
    w: Wiring<'a>,
    next_pub: Instant,
    next_diag: Instant,
    next_status: Instant,
    /// A frame was asked of the simulation and has not come yet.
    frame_requested: bool,
    last_second: LastSecond,
    last_error_logged: Option<String>,
    warnings_logged: usize,
}

impl<'a> IoLoop<'a> {
    fn new(w: Wiring<'a>) -> IoLoop<'a> {
        IoLoop {
            w,
            next_pub: Instant::now(),
            next_diag: Instant::now() + Duration::from_secs(1),
            next_status: Instant::now() + Duration::from_secs(1),
            frame_requested: false,
            last_second: LastSecond::default(),
            last_error_logged: None,
            warnings_logged: 0,
        }
    }

    fn pass(&mut self) {
        let p = self.w.current.lock().unwrap().clone();
        for (level, line) in self.w.log_rx.try_iter().chain(self.w.haptic_log.try_iter()) {
            match level {
                log::Level::Warn | log::Level::Error => say!(self.w.node, Warn, "{line}"),
                _ => say!(self.w.node, Info, "{line}"),
            }
        }
        let st: Status = self.w.shared.status.lock().unwrap().clone();
        let (mut counts, held) = {
            let ps = self.w.poses.lock().unwrap();
            (ps.counts, ps.held.clone())
        };
        // poses a newer one overtook before a step, in the simulation
        counts.coalesced += st.poses_superseded;
        counts.applied = counts.applied.saturating_sub(st.poses_superseded);
        let dropped_poses_total = counts.dropped() + counts.decode_errors;
        self.log_sim_messages(&st);
        let now = Instant::now();
        self.frame_when_due(now, &st, &p);
        self.diagnostics_when_due(now, &st, &p, &counts, held, dropped_poses_total);
        self.status_line_when_due(now, &st, dropped_poses_total);
    }

    /// Logs the simulation's new warnings, and its last error when it changes.
    fn log_sim_messages(&mut self, st: &Status) {
        for w in st.warnings.iter().skip(self.warnings_logged) {
            say!(self.w.node, Warn, "{w}");
        }
        self.warnings_logged = st.warnings.len();
        if st.last_error != self.last_error_logged {
            if let Some(e) = &st.last_error {
                say!(self.w.node, Error, "{e}");
            }
            self.last_error_logged = st.last_error.clone();
        }
    }

    /// Cloud and scalars at `publish_rate`: asks the simulation for a frame
    /// when one is due and publishes it once it has come.
    fn frame_when_due(&mut self, now: Instant, st: &Status, p: &NodeParams) {
        if now >= self.next_pub && !self.frame_requested {
            self.w.shared.want_frame.store(true, Ordering::SeqCst);
            self.frame_requested = true;
        }
        if !self.frame_requested {
            return;
        }
        if let Some(frame) = self.w.shared.frame.lock().unwrap().take() {
            self.frame_requested = false;
            self.next_pub += Duration::from_secs_f64(1.0 / p.publish_rate);
            if self.next_pub < now {
                self.next_pub = now;
            }
            self.w.ep.publish_frame(&frame, st, p);
        }
    }

    /// Diagnostics at 1 Hz.
    fn diagnostics_when_due(
        &mut self,
        now: Instant,
        st: &Status,
        p: &NodeParams,
        poses: &PoseCounters,
        tools_held: Vec<String>,
        dropped_poses_total: u64,
    ) {
        if now < self.next_diag {
            return;
        }
        self.next_diag += Duration::from_secs(1);
        let health = self.last_second.health(st, dropped_poses_total, tools_held);
        let counts = NodeCounts {
            poses,
            dropped_poses_total,
            parameter_sets_rejected: self.w.gate.lock().unwrap().rejected,
            record_dropped: self.w.ep.record.as_ref().map(|r| r.tx.dropped()),
            services: self.w.services.counts(),
        };
        let status = diagnostics::status(self.w.fqn, st, p, &health, &counts);
        self.w.ep.publish_diagnostics(status);
    }

    /// The one-line status on stdout, every second (if enabled).
    fn status_line_when_due(&mut self, now: Instant, st: &Status, dropped_poses_total: u64) {
        if !(self.w.status_line && now >= self.next_status) {
            return;
        }
        self.next_status += Duration::from_secs(1);
        let r = &st.report;
        println!(
            "[{}] t={:.2}s n={} target={} s={:.2} rtf={:.2} h={:.4}m beta={:.0}Pa KE={:.3e}J step={:.2}ms misses={} dropped_poses={}",
            self.w.fqn,
            st.sim_time,
            r.step.particles,
            r.target_particles,
            r.transition_progress,
            st.real_time_factor,
            r.step.h,
            r.step.stiffness,
            r.step.kinetic_energy,
            r.compute_time_s * 1e3,
            st.deadline_misses,
            dropped_poses_total
        );
    }
}
