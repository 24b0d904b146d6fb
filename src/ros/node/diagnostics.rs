//! The node's `/diagnostics`: health over the last second, and the one
//! status with its key/values (docs/node.md lists them).

use ros2_interfaces_jazzy_serde as m;

use m::diagnostic_msgs::msg::{DiagnosticArray, DiagnosticStatus, KeyValue};
use m::std_msgs::msg::Header;

use super::super::diag::{self, Health};
use super::super::pose::PoseCounters;
use super::super::services::ServiceCounts;
use super::endpoints::Endpoints;
use super::publish::stamp_now;
use crate::live::params::{self, NodeParams};
use crate::live::sim_thread::Status;

/// The totals at the previous diagnostics, so that each reports its last second.
#[derive(Debug, Default)]
pub(super) struct LastSecond {
    dropped_poses: u64,
    deadline_misses: u64,
    steps: u64,
    quarantined: u64,
}

impl LastSecond {
    /// Health since the previous call; remembers the totals for the next.
    pub fn health(
        &mut self,
        st: &Status,
        dropped_poses_total: u64,
        tools_held: Vec<String>,
    ) -> Health {
        let health = Health {
            real_time_factor: st.real_time_factor,
            deadline_misses: st.deadline_misses - self.deadline_misses,
            steps: st.steps.saturating_sub(self.steps),
            dropped_poses: dropped_poses_total - self.dropped_poses,
            quarantined: st.quarantined_total - self.quarantined,
            step_error: st.step_error.clone(),
            tools_held,
        };
        *self = LastSecond {
            dropped_poses: dropped_poses_total,
            deadline_misses: st.deadline_misses,
            steps: st.steps,
            quarantined: st.quarantined_total,
        };
        health
    }
}

/// The node's own counts, reported next to the simulation's.
pub(super) struct NodeCounts<'a> {
    pub poses: &'a PoseCounters,
    /// Dropped and undecodable poses since start.
    pub dropped_poses_total: u64,
    pub parameter_sets_rejected: u64,
    /// Messages the bag's writer was too far behind to take (None: not recording).
    pub record_dropped: Option<u64>,
    /// Requests of the service layer by wire form, and those dropped.
    pub services: ServiceCounts,
}

/// The status of node `fqn`: its level and message from [`diag::assess`],
/// then the key/values in their published order.
pub(super) fn status(
    fqn: &str,
    st: &Status,
    p: &NodeParams,
    health: &Health,
    counts: &NodeCounts,
) -> DiagnosticStatus {
    let (level, message) = diag::assess(health);
    let kv = |k: &str, v: String| KeyValue {
        key: k.into(),
        value: v,
    };
    let r = &st.report;
    let a = &st.adapt;
    let mut status = DiagnosticStatus {
        level,
        name: format!("{}: simulation", fqn.trim_start_matches('/')),
        message,
        hardware_id: fqn.to_string(),
        values: vec![
            kv("particles", r.step.particles.to_string()),
            kv("target_particles", r.target_particles.to_string()),
            kv(
                "transition_progress",
                format!("{:.3}", r.transition_progress),
            ),
            kv(
                "queued_particles",
                r.queued_particles
                    .map(|n| n.to_string())
                    .unwrap_or_default(),
            ),
            kv("adaptive", a.enabled.to_string()),
            kv("min_particles", a.min_particles.to_string()),
            kv("max_particles", a.max_particles.to_string()),
            kv("transition_time_s", format!("{}", a.transition_time)),
            kv("mass_compensation", a.compensation.name().to_string()),
            kv("ramp", params::ramp_name(a.ramp).to_string()),
            kv("selection", params::selection_name(a.selection).to_string()),
            kv("budget", format!("{}", a.budget)),
            kv("decision_period_s", format!("{}", a.decision_period)),
            kv("filter_time_s", format!("{}", a.filter_time)),
            kv("hysteresis", format!("{}", a.hysteresis)),
            kv("max_change", format!("{}", a.max_change)),
            kv("real_time_factor", format!("{:.3}", st.real_time_factor)),
            kv("deadline_misses_last_s", health.deadline_misses.to_string()),
            kv("deadline_misses_total", st.deadline_misses.to_string()),
            kv("dropped_sim_time_s", format!("{:.3}", st.dropped_time)),
            kv(
                "compute_time_per_step_s",
                format!("{:.6}", r.compute_time_s),
            ),
            kv(
                "last_step_compute_time_s",
                format!("{:.6}", r.step_compute_s),
            ),
            kv("dt_s", format!("{}", p.solver.dt)),
            kv("kernel_radius_m", format!("{:.5}", r.step.h)),
            kv("stiffness_pa", format!("{:.1}", r.step.stiffness)),
            kv("sim_time_s", format!("{:.3}", st.sim_time)),
            kv("total_mass_kg", format!("{}", r.step.total_mass)),
            kv("max_speed_m_s", format!("{:.4}", r.step.max_speed)),
            kv("dropped_poses_last_s", health.dropped_poses.to_string()),
            kv(
                "dropped_poses_total",
                counts.dropped_poses_total.to_string(),
            ),
            kv("pose_timeout_s", format!("{}", p.pose_timeout)),
            kv("tools_held", health.tools_held.join(",")),
        ],
    };
    status.values.extend(
        counts
            .poses
            .key_values()
            .into_iter()
            .map(|(k, v)| kv(k, v.to_string())),
    );
    status.values.extend([
        kv(
            "parameter_sets_rejected_total",
            counts.parameter_sets_rejected.to_string(),
        ),
        kv(
            "service_requests_fastdds_total",
            counts.services.fastdds.to_string(),
        ),
        kv(
            "service_requests_cyclone_total",
            counts.services.cyclone.to_string(),
        ),
        kv(
            "service_requests_dropped_total",
            counts.services.dropped.to_string(),
        ),
        kv(
            "haptic_samples_dropped_total",
            st.haptic_dropped.to_string(),
        ),
        kv(
            "step_start_late_p99_ms",
            format!("{:.3}", st.jitter.quantile(0.99) * 1e3),
        ),
        kv("quarantined_last_s", health.quarantined.to_string()),
        kv("quarantined_total", st.quarantined_total.to_string()),
        kv("resets", st.resets.to_string()),
    ]);
    if let Some(n) = counts.record_dropped {
        status
            .values
            .push(kv("record_dropped_total", n.to_string()));
    }
    status
}

impl Endpoints {
    /// Publishes `status` as the one entry of a `/diagnostics` message.
    pub fn publish_diagnostics(&self, status: DiagnosticStatus) {
        let _ = self.diag.publish(DiagnosticArray {
            header: Header {
                stamp: stamp_now(),
                frame_id: String::new(),
            },
            status: vec![status],
        });
    }
}
