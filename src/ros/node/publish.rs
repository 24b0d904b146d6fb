//! One published frame: the simulation's frame and status as the cloud,
//! the scalar topics, `~/state`, and the tools' TF.

use ros2_interfaces_jazzy_serde as m;

use m::builtin_interfaces::msg::Time;
use m::geometry_msgs::msg::{Quaternion, Transform, TransformStamped, Vector3};
use m::std_msgs::msg::{Float64, Header, UInt32};

use super::super::cloud::{pack_cloud, CloudField};
use super::super::msgs::FluidState;
use super::endpoints::{Endpoints, TfMessage};
use crate::live::params::NodeParams;
use crate::live::sim_thread::{Frame, Status};

/// Wall-clock time now, as a message stamp.
pub(super) fn stamp_now() -> Time {
    let d = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .unwrap_or_default();
    Time {
        sec: d.as_secs() as i32,
        nanosec: d.subsec_nanos(),
    }
}

pub(super) fn v3(v: &nalgebra::Vector3<f64>) -> Vector3 {
    Vector3 {
        x: v.x,
        y: v.y,
        z: v.z,
    }
}

impl Endpoints {
    /// Publishes `frame` and the status `st` that goes with it, all under
    /// one stamp. A publish that fails drops that message only.
    pub fn publish_frame(&self, frame: &Frame, st: &Status, p: &NodeParams) {
        let header = Header {
            stamp: stamp_now(),
            frame_id: p.frame_id.clone(),
        };
        let extra: Vec<CloudField> = p
            .cloud_fields
            .iter()
            .filter_map(|f| CloudField::parse(f))
            .collect();
        let cloud = pack_cloud(
            header.clone(),
            &frame.pos,
            &frame.vel,
            &frame.density,
            &extra,
        );
        if let Some(rec) = &self.record {
            rec.tx.send(
                &rec.topics.particles,
                "sensor_msgs/msg/PointCloud2",
                &header.stamp,
                &cloud,
            );
        }
        if let Err(e) = self.cloud.publish(cloud) {
            log::debug!("cloud frame dropped: {e:?}");
        }
        let r = &st.report;
        let _ = self.count.publish(UInt32 {
            data: r.step.particles as u32,
        });
        let _ = self.h.publish(Float64 { data: r.step.h });
        let _ = self.beta.publish(Float64 {
            data: r.step.stiffness,
        });
        let _ = self.ke.publish(Float64 {
            data: r.step.kinetic_energy,
        });
        let state = FluidState {
            header: header.clone(),
            count: r.step.particles as u32,
            target_count: r.target_particles as u32,
            kernel_radius: r.step.h,
            stiffness: r.step.stiffness,
            kinetic_energy: r.step.kinetic_energy,
            sum_v2: r.step.sum_v2,
            density_error_mean_pct: r.step.density_error_mean_pct,
            density_error_max_pct: r.step.density_error_max_pct,
            compute_time: r.compute_time_s,
            real_time_factor: st.real_time_factor,
            transition_progress: r.transition_progress,
            sim_time: st.sim_time,
            deadline_misses: st.deadline_misses,
        };
        if let Some(rec) = &self.record {
            let ty = "adaptive_sph/msg/FluidState";
            rec.tx.send(&rec.topics.state, ty, &header.stamp, &state);
        }
        let _ = self.state.publish(state);
        self.publish_tools(&header, st);
    }

    /// One TF message with every tool's pose (their wrenches go out every
    /// step from the haptic publisher).
    fn publish_tools(&self, header: &Header, st: &Status) {
        let mut tfs = Vec::new();
        for (frame, ts) in self.tool_frames.iter().zip(st.tools.iter()) {
            let q = ts.pose.rotation.quaternion();
            tfs.push(TransformStamped {
                header: header.clone(),
                child_frame_id: frame.clone(),
                transform: Transform {
                    translation: v3(&ts.pose.translation.vector),
                    rotation: Quaternion {
                        x: q.i,
                        y: q.j,
                        z: q.k,
                        w: q.w,
                    },
                },
            });
        }
        if !tfs.is_empty() {
            let msg = TfMessage { transforms: tfs };
            if let Some(rec) = &self.record {
                rec.tx.send(
                    &rec.topics.tf,
                    "tf2_msgs/msg/TFMessage",
                    &header.stamp,
                    &msg,
                );
            }
            let _ = self.tf.publish(msg);
        }
    }
}
