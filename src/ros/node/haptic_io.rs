//! The haptic path, off the I/O loop's schedule: one thread per tool takes
//! its poses the moment they arrive (no polling pass) and hands the newest
//! accepted one to the simulation; one thread publishes each step's wrench
//! and tool state as soon as the simulation hands them over.

use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::mpsc::{self, Receiver, SyncSender};
use std::sync::{Arc, Mutex};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

use nalgebra::Vector3;
use ros2_interfaces_jazzy_serde as m;

use m::builtin_interfaces::msg::Time;
use m::geometry_msgs::msg::{Point, Pose, Quaternion, Twist, Wrench, WrenchStamped};
use m::std_msgs::msg::Header;

use super::super::msgs::ToolState;
use super::super::pose::PoseCounters;
use super::endpoints::{ToolIn, ToolOut};
use super::publish::v3;
use super::record::Recording;
use crate::live::params::NodeParams;
use crate::live::sim_thread::{wall_seconds, Command, HapticSample, PoseSample};

/// How often a tool thread without poses looks at the stop flag and the
/// dead-man [s]: the dead-man's resolution.
const IDLE_WAKE: Duration = Duration::from_millis(10);

/// Steps the publisher may fall behind before samples are dropped
/// (counted by the simulation): a quarter second at dt = 1 ms.
pub const HAPTIC_QUEUE: usize = 256;

/// What the pose threads report to the I/O loop.
#[derive(Debug, Default)]
pub(super) struct PoseShared {
    pub counts: PoseCounters,
    /// Tools the dead-man holds now.
    pub held: Vec<String>,
}

/// A log line from a haptic thread for the I/O loop (rosout lives there).
pub(super) type LogLine = (log::Level, String);

/// What every tool thread shares.
pub(super) struct PoseWiring {
    pub cmd_tx: mpsc::Sender<Command>,
    pub log_tx: mpsc::Sender<LogLine>,
    pub shared: Arc<Mutex<PoseShared>>,
    pub current: Arc<Mutex<NodeParams>>,
    /// The scene's container (lo, hi), for the pose bounds check.
    pub bounds: (Vector3<f64>, Vector3<f64>),
    pub stop: Arc<AtomicBool>,
    /// The node's bag: accepted poses go into it.
    pub record: Option<Recording>,
}

/// Starts one pose thread per tool.
pub(super) fn spawn_pose_threads(
    tools: Vec<ToolIn>,
    w: &PoseWiring,
) -> std::io::Result<Vec<JoinHandle<()>>> {
    tools
        .into_iter()
        .enumerate()
        .map(|(k, t)| {
            let w = PoseWiring {
                cmd_tx: w.cmd_tx.clone(),
                log_tx: w.log_tx.clone(),
                shared: w.shared.clone(),
                current: w.current.clone(),
                bounds: w.bounds,
                stop: w.stop.clone(),
                record: w.record.clone(),
            };
            std::thread::Builder::new()
                .name(format!("sph_pose_{k}"))
                .spawn(move || pose_thread(k, t, w))
        })
        .collect()
}

fn pose_thread(k: usize, mut t: ToolIn, w: PoseWiring) {
    smol::block_on(async {
        while !w.stop.load(Ordering::SeqCst) {
            let next = smol::future::or(async { Some(t.pose_sub.async_take().await) }, async {
                smol::Timer::after(IDLE_WAKE).await;
                None
            })
            .await;
            let p = w.current.lock().unwrap().clone();
            if let Some(r) = next {
                take_one(k, &mut t, &w, &p, r);
            }
            hold_if_silent(k, &mut t, &w, &p);
        }
    });
}

/// Checks and counts one sample; an accepted pose goes to the simulation
/// at once (it applies the newest one of each tool before its next step).
fn take_one(
    k: usize,
    t: &mut ToolIn,
    w: &PoseWiring,
    p: &NodeParams,
    r: ros2_client::ReadResult<(m::geometry_msgs::msg::PoseStamped, ros2_client::MessageInfo)>,
) {
    let (lo, hi) = w.bounds;
    let arrival = wall_seconds();
    let mut sh = w.shared.lock().unwrap();
    match r {
        Ok((msg, _)) => {
            match t
                .intake
                .offer(&msg, arrival, lo, hi, p.pose_margin, &mut sh.counts)
            {
                Ok(()) => {
                    if let Some(rec) = &w.record {
                        let topic = &rec.topics.tools[k].0;
                        let at = time_of(arrival);
                        rec.tx
                            .send(topic, "geometry_msgs/msg/PoseStamped", &at, &msg);
                    }
                    if let Some(pose) = t.intake.take(&mut sh.counts) {
                        let stamp = (msg.header.stamp.sec, msg.header.stamp.nanosec);
                        let _ = w.cmd_tx.send(Command::ToolPose(
                            k,
                            PoseSample {
                                pose,
                                stamp,
                                arrival,
                            },
                        ));
                    }
                    if t.deadman.accepted(Instant::now()) {
                        sh.held.retain(|n| n != &t.name);
                        let _ = w.log_tx.send((
                            log::Level::Info,
                            format!("tool {}: poses again, released", t.name),
                        ));
                    }
                }
                Err(why) => log::debug!("tool {}: pose not used ({why:?})", t.name),
            }
        }
        Err(e) => {
            sh.counts.received += 1;
            sh.counts.decode_errors += 1;
            // rustdds consumes the sample that failed; go on
            log::debug!("tool {}: undecodable pose sample: {e:?}", t.name);
        }
    }
}

/// The dead-man: a tool without poses for `pose_timeout` is held still.
fn hold_if_silent(k: usize, t: &mut ToolIn, w: &PoseWiring, p: &NodeParams) {
    if t.deadman.expired(Instant::now(), p.pose_timeout) {
        let _ = w.cmd_tx.send(Command::HoldTool(k));
        w.shared.lock().unwrap().held.push(t.name.clone());
        let _ = w.log_tx.send((
            log::Level::Warn,
            format!(
                "tool {}: no pose for {} s (pose_timeout), holding still",
                t.name, p.pose_timeout
            ),
        ));
    }
}

/// The channel the simulation hands its samples to, and the publisher
/// thread on its other end.
pub(super) fn spawn_publisher(
    tools: Vec<ToolOut>,
    current: Arc<Mutex<NodeParams>>,
    stop: Arc<AtomicBool>,
    record: Option<Recording>,
) -> std::io::Result<(SyncSender<HapticSample>, JoinHandle<()>)> {
    let (tx, rx) = mpsc::sync_channel(HAPTIC_QUEUE);
    let h = std::thread::Builder::new()
        .name("sph_wrench".into())
        .spawn(move || publisher_thread(tools, rx, current, stop, record))?;
    Ok((tx, h))
}

fn publisher_thread(
    tools: Vec<ToolOut>,
    rx: Receiver<HapticSample>,
    current: Arc<Mutex<NodeParams>>,
    stop: Arc<AtomicBool>,
    record: Option<Recording>,
) {
    while !stop.load(Ordering::SeqCst) {
        match rx.recv_timeout(Duration::from_millis(100)) {
            Ok(s) => {
                let frame_id = current.lock().unwrap().frame_id.clone();
                publish_sample(&tools, &s, &frame_id, record.as_ref());
            }
            Err(mpsc::RecvTimeoutError::Timeout) => {}
            Err(mpsc::RecvTimeoutError::Disconnected) => break,
        }
    }
}

fn time_of(seconds: f64) -> Time {
    let sec = seconds.floor();
    Time {
        sec: sec as i32,
        nanosec: (((seconds - sec) * 1e9) as u32).min(999_999_999),
    }
}

fn wrench(w: &crate::solver::Wrench) -> Wrench {
    Wrench {
        force: v3(&w.force),
        torque: v3(&w.torque),
    }
}

fn row_major(m: &nalgebra::Matrix3<f64>) -> [f64; 9] {
    let mut a = [0.0; 9];
    for i in 0..3 {
        for j in 0..3 {
            a[3 * i + j] = m[(i, j)];
        }
    }
    a
}

/// Each tool's wrench (tool frame, as TF gives it) and state (world
/// frame), stamped with the wall time the step ended. A publish that fails
/// drops that message only.
fn publish_sample(tools: &[ToolOut], s: &HapticSample, frame_id: &str, record: Option<&Recording>) {
    let stamp = time_of(s.wall_time);
    for (k, (out, t)) in tools.iter().zip(&s.tools).enumerate() {
        let inv = t.pose.rotation.inverse();
        let wrench_msg = WrenchStamped {
            header: Header {
                stamp: stamp.clone(),
                frame_id: out.frame.clone(),
            },
            wrench: Wrench {
                force: v3(&(inv * t.wrench.force)),
                torque: v3(&(inv * t.wrench.torque)),
            },
        };
        let q = t.pose.rotation.quaternion();
        let p = t.pose.translation.vector;
        let state_msg = ToolState {
            header: Header {
                stamp: stamp.clone(),
                frame_id: frame_id.to_string(),
            },
            step: s.step,
            sim_time: s.sim_time,
            pose_stamp: Time {
                sec: t.pose_stamp.0,
                nanosec: t.pose_stamp.1,
            },
            pose: Pose {
                position: Point {
                    x: p.x,
                    y: p.y,
                    z: p.z,
                },
                orientation: Quaternion {
                    x: q.i,
                    y: q.j,
                    z: q.k,
                    w: q.w,
                },
            },
            twist: Twist {
                linear: v3(&t.velocity),
                angular: v3(&t.angular_velocity),
            },
            wrench: wrench(&t.wrench),
            wrench_filtered: wrench(&t.filtered),
            saturated: t.saturated,
            model_force: v3(&t.model.force),
            stiffness: row_major(&t.model.stiffness),
            damping: row_major(&t.model.damping),
            model_torque: v3(&t.model.torque),
            torque_stiffness: row_major(&t.model.torque_stiffness),
            torque_damping: row_major(&t.model.torque_damping),
            model_valid: t.model.valid,
        };
        if let Some(rec) = record {
            let (_, wrench_topic, state_topic) = &rec.topics.tools[k];
            let ty = "geometry_msgs/msg/WrenchStamped";
            rec.tx.send(wrench_topic, ty, &stamp, &wrench_msg);
            let ty = "adaptive_sph/msg/ToolState";
            rec.tx.send(state_topic, ty, &stamp, &state_msg);
        }
        let _ = out.wrench_pub.publish(wrench_msg);
        let _ = out.state_pub.publish(state_msg);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn wall_seconds_as_stamp() {
        let t = time_of(1_700_000_000.25);
        assert_eq!(t.sec, 1_700_000_000);
        // 0.25 s, to the f64 resolution at 1.7e9 s (~0.24 µs)
        assert!((t.nanosec as i64 - 250_000_000).abs() < 1_000);
        let m = nalgebra::Matrix3::new(1.0, 2.0, 3.0, 4.0, 5.0, 6.0, 7.0, 8.0, 9.0);
        assert_eq!(row_major(&m), [1.0, 2.0, 3.0, 4.0, 5.0, 6.0, 7.0, 8.0, 9.0]);
    }
}
