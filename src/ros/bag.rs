//! ROS 2 bags in MCAP (Jazzy's default storage): the fluid, its state, the
//! tools' poses and wrenches and TF, as CDR with `ros2msg` schemas, so that
//! `ros2 bag info/play` and Foxglove open them. [`BagWriter`] writes what
//! it is given; [`Recorder`] turns a simulation's steps into messages under
//! the node's default topic names.

use std::collections::BTreeMap;
use std::fs::File;
use std::io::BufWriter;
use std::path::Path;

use anyhow::Context;
use ros2_interfaces_jazzy_serde as m;
use serde::Serialize;

use m::builtin_interfaces::msg::Time;
use m::geometry_msgs::msg::{
    Point, Pose, PoseStamped, Quaternion, Transform, TransformStamped, Vector3, Wrench,
    WrenchStamped,
};
use m::std_msgs::msg::Header;

use super::cloud::{pack_cloud, CloudField};
use super::msgs::FluidState;
use super::names::NameResolver;
use super::node::{cdr_le, TfMessage};
use crate::sim::{SimReport, Simulation};
use crate::Scene;

// ------------------------------------------------------------ schemas

/// The message definitions, fields only (what a decoder needs), as in the
/// Jazzy interface packages and msg/FluidState.msg.
const TIME: &str = "int32 sec\nuint32 nanosec\n";
const HEADER: &str = "builtin_interfaces/Time stamp\nstring frame_id\n";
const POINT_FIELD: &str = "uint8 INT8 = 1\nuint8 UINT8 = 2\nuint8 INT16 = 3\nuint8 UINT16 = 4\n\
uint8 INT32 = 5\nuint8 UINT32 = 6\nuint8 FLOAT32 = 7\nuint8 FLOAT64 = 8\n\
string name\nuint32 offset\nuint8 datatype\nuint32 count\n";
const POINT_CLOUD2: &str = "std_msgs/Header header\nuint32 height\nuint32 width\n\
PointField[] fields\nbool is_bigendian\nuint32 point_step\nuint32 row_step\nuint8[] data\n\
bool is_dense\n";
const XYZ: &str = "float64 x\nfloat64 y\nfloat64 z\n";
const QUATERNION: &str = "float64 x\nfloat64 y\nfloat64 z\nfloat64 w\n";
const POSE: &str = "Point position\nQuaternion orientation\n";
const POSE_STAMPED: &str = "std_msgs/Header header\nPose pose\n";
const WRENCH: &str = "Vector3 force\nVector3 torque\n";
const WRENCH_STAMPED: &str = "std_msgs/Header header\nWrench wrench\n";
const TRANSFORM: &str = "Vector3 translation\nQuaternion rotation\n";
const TRANSFORM_STAMPED: &str =
    "std_msgs/Header header\nstring child_frame_id\nTransform transform\n";
const TF_MESSAGE: &str = "geometry_msgs/TransformStamped[] transforms\n";
const FLUID_STATE: &str = include_str!("../../msg/FluidState.msg");
const TOOL_STATE: &str = include_str!("../../msg/ToolState.msg");
const TWIST: &str = "Vector3 linear\nVector3 angular\n";

/// The rosbag2 layout of a `ros2msg` schema: the type's definition, then
/// each type it uses after a line of 80 `=` and `MSG: pkg/Type`.
fn schema_text(main: &str, deps: &[(&str, &str)]) -> String {
    let mut s = main.to_string();
    for (name, body) in deps {
        s.push_str(&"=".repeat(80));
        s.push_str(&format!("\nMSG: {name}\n{body}"));
    }
    s
}

/// (ROS type name, schema text) of every type a bag holds.
fn schemas() -> Vec<(&'static str, String)> {
    let header = [
        ("std_msgs/Header", HEADER),
        ("builtin_interfaces/Time", TIME),
    ];
    let with_header = |main: &str, more: &[(&'static str, &'static str)]| {
        let mut deps = header.to_vec();
        deps.extend_from_slice(more);
        schema_text(main, &deps)
    };
    vec![
        (
            "sensor_msgs/msg/PointCloud2",
            with_header(POINT_CLOUD2, &[("sensor_msgs/PointField", POINT_FIELD)]),
        ),
        ("adaptive_sph/msg/FluidState", with_header(FLUID_STATE, &[])),
        (
            "adaptive_sph/msg/ToolState",
            with_header(
                TOOL_STATE,
                &[
                    ("geometry_msgs/Pose", POSE),
                    ("geometry_msgs/Point", XYZ),
                    ("geometry_msgs/Quaternion", QUATERNION),
                    ("geometry_msgs/Twist", TWIST),
                    ("geometry_msgs/Vector3", XYZ),
                    ("geometry_msgs/Wrench", WRENCH),
                ],
            ),
        ),
        (
            "geometry_msgs/msg/PoseStamped",
            with_header(
                POSE_STAMPED,
                &[
                    ("geometry_msgs/Pose", POSE),
                    ("geometry_msgs/Point", XYZ),
                    ("geometry_msgs/Quaternion", QUATERNION),
                ],
            ),
        ),
        (
            "geometry_msgs/msg/WrenchStamped",
            with_header(
                WRENCH_STAMPED,
                &[
                    ("geometry_msgs/Wrench", WRENCH),
                    ("geometry_msgs/Vector3", XYZ),
                ],
            ),
        ),
        (
            "tf2_msgs/msg/TFMessage",
            schema_text(
                TF_MESSAGE,
                &[
                    ("geometry_msgs/TransformStamped", TRANSFORM_STAMPED),
                    ("std_msgs/Header", HEADER),
                    ("builtin_interfaces/Time", TIME),
                    ("geometry_msgs/Transform", TRANSFORM),
                    ("geometry_msgs/Vector3", XYZ),
                    ("geometry_msgs/Quaternion", QUATERNION),
                ],
            ),
        ),
    ]
}

// ------------------------------------------------------------ writer

/// An MCAP file with the ROS 2 profile: one channel per topic, CDR
/// messages, log time = publish time = the header stamp.
pub struct BagWriter {
    w: mcap::Writer<BufWriter<File>>,
    schema_ids: BTreeMap<&'static str, u16>,
    channels: BTreeMap<String, u16>,
    sequence: u32,
    messages: u64,
    bytes: u64,
}

/// Bytes a message adds to a file beside its payload: its Message record
/// (opcode, length, channel, sequence, two times) and its entry in the
/// chunk's message index (time, offset).
pub const MESSAGE_OVERHEAD: u64 = (1 + 8 + 2 + 4 + 8 + 8) + (8 + 8);

impl BagWriter {
    pub fn create(path: &Path) -> anyhow::Result<BagWriter> {
        let file = File::create(path).with_context(|| format!("creating {}", path.display()))?;
        let opts = mcap::WriteOptions::new()
            .profile("ros2")
            .library(concat!("adaptive_sph ", env!("CARGO_PKG_VERSION")));
        let mut w = opts
            .create(BufWriter::new(file))
            .with_context(|| format!("starting the MCAP file {}", path.display()))?;
        let mut schema_ids = BTreeMap::new();
        for (name, text) in schemas() {
            let id = w.add_schema(name, "ros2msg", text.as_bytes())?;
            schema_ids.insert(name, id);
        }
        Ok(BagWriter {
            w,
            schema_ids,
            channels: BTreeMap::new(),
            sequence: 0,
            messages: 0,
            bytes: 0,
        })
    }

    /// Writes `msg` of ROS type `ty` on `topic` at `stamp_ns` (ns since the
    /// Unix epoch).
    pub fn write<T: Serialize>(
        &mut self,
        topic: &str,
        ty: &'static str,
        stamp_ns: u64,
        msg: &T,
    ) -> anyhow::Result<()> {
        self.write_cdr(topic, ty, stamp_ns, &cdr_le(msg))
    }

    /// [`BagWriter::write`] of a message already in CDR (with its
    /// encapsulation header).
    pub fn write_cdr(
        &mut self,
        topic: &str,
        ty: &'static str,
        stamp_ns: u64,
        cdr: &[u8],
    ) -> anyhow::Result<()> {
        let channel_id = match self.channels.get(topic) {
            Some(&id) => id,
            None => {
                let schema = *self
                    .schema_ids
                    .get(ty)
                    .ok_or_else(|| anyhow::anyhow!("no schema for {ty}"))?;
                let id = self.w.add_channel(schema, topic, "cdr", &BTreeMap::new())?;
                self.channels.insert(topic.to_string(), id);
                id
            }
        };
        self.sequence = self.sequence.wrapping_add(1);
        self.w.write_to_known_channel(
            &mcap::records::MessageHeader {
                channel_id,
                sequence: self.sequence,
                log_time: stamp_ns,
                publish_time: stamp_ns,
            },
            cdr,
        )?;
        self.messages += 1;
        self.bytes += cdr.len() as u64 + MESSAGE_OVERHEAD;
        Ok(())
    }

    /// Bytes the messages written so far take in the file, with their index
    /// entries (the file adds a fixed part: header, schemas and channels
    /// twice, chunk and summary records, about 15 kB).
    pub fn bytes(&self) -> u64 {
        self.bytes
    }

    /// Messages written so far.
    pub fn messages(&self) -> u64 {
        self.messages
    }

    /// Writes the summary and index and closes the file.
    pub fn finish(mut self) -> anyhow::Result<u64> {
        self.w.finish()?;
        Ok(self.messages)
    }
}

// ------------------------------------------------------------ names

/// The names a bag files messages under: the node's resolved topics and
/// its tools' TF frames (the node's recording and the offline one alike).
#[derive(Debug, Clone)]
pub struct Topics {
    pub particles: String,
    pub state: String,
    pub tf: String,
    /// Per tool, in the scene's order: (pose, wrench, state).
    pub tools: Vec<(String, String, String)>,
    /// Per tool: its TF child frame, `<node>_<tool>`.
    pub frames: Vec<String>,
}

impl Topics {
    pub fn new(r: &NameResolver, scene: &Scene) -> Topics {
        Topics {
            particles: r.resolve("~/particles"),
            state: r.resolve("~/state"),
            tf: r.resolve("/tf"),
            tools: scene
                .tools
                .iter()
                .map(|t| {
                    let b = format!("~/tools/{}", t.name);
                    (
                        r.resolve(&format!("{b}/pose")),
                        r.resolve(&format!("{b}/wrench")),
                        r.resolve(&format!("{b}/state")),
                    )
                })
                .collect(),
            frames: scene
                .tools
                .iter()
                .map(|t| tool_frame(r.node_name(), &t.name))
                .collect(),
        }
    }
}

/// A tool's TF child frame (and the frame of its wrench).
pub fn tool_frame(node_name: &str, tool: &str) -> String {
    format!("{node_name}_{tool}")
}

// ------------------------------------------------------------ recorder

/// What a [`Recorder`] writes, and under which names.
#[derive(Debug, Clone)]
pub struct RecordOptions {
    /// The names to write under (the node's defaults for the scene).
    pub topics: Topics,
    /// Frame of the cloud and the poses.
    pub frame_id: String,
    /// Cloud fields beyond x, y, z (`speed`, `density`).
    pub cloud_fields: Vec<CloudField>,
    /// Steps between two frames of the cloud, the state and TF (poses and
    /// wrenches go every step, as the node's haptic loop sends them).
    pub every: u64,
    /// Wall-clock time the run's t = 0 maps to [ns since the Unix epoch].
    pub start_ns: u64,
}

/// Writes a simulation's steps into a bag.
pub struct Recorder {
    bag: BagWriter,
    o: RecordOptions,
    steps: u64,
}

fn time_of(ns: u64) -> Time {
    Time {
        sec: (ns / 1_000_000_000) as i32,
        nanosec: (ns % 1_000_000_000) as u32,
    }
}

fn v3(v: &nalgebra::Vector3<f64>) -> Vector3 {
    Vector3 {
        x: v.x,
        y: v.y,
        z: v.z,
    }
}

fn quat(q: &nalgebra::UnitQuaternion<f64>) -> Quaternion {
    Quaternion {
        x: q.i,
        y: q.j,
        z: q.k,
        w: q.w,
    }
}

impl Recorder {
    pub fn create(path: &Path, o: RecordOptions) -> anyhow::Result<Recorder> {
        anyhow::ensure!(o.every >= 1, "the frame interval must be >= 1 step");
        Ok(Recorder {
            bag: BagWriter::create(path)?,
            o,
            steps: 0,
        })
    }

    fn stamp_ns(&self, sim_time: f64) -> u64 {
        self.o.start_ns + (sim_time.max(0.0) * 1e9).round() as u64
    }

    /// The state at the start, before the first step: a frame.
    pub fn start(&mut self, sim: &Simulation) -> anyhow::Result<()> {
        self.frame(sim, None, 0.0)
    }

    /// After a step: the tools' poses and wrenches, and every `every`-th
    /// step a frame. `wall_s` is the run's wall time so far (for the
    /// real-time factor).
    pub fn after_step(
        &mut self,
        sim: &Simulation,
        r: &SimReport,
        wall_s: f64,
    ) -> anyhow::Result<()> {
        self.steps += 1;
        let s = sim.solver();
        let ns = self.stamp_ns(s.time());
        let header = Header {
            stamp: time_of(ns),
            frame_id: self.o.frame_id.clone(),
        };
        for (t, (pose_topic, wrench_topic, _)) in s.tools().iter().zip(&self.o.topics.tools) {
            let pose = PoseStamped {
                header: header.clone(),
                pose: Pose {
                    position: Point {
                        x: t.pose.translation.x,
                        y: t.pose.translation.y,
                        z: t.pose.translation.z,
                    },
                    orientation: quat(&t.pose.rotation),
                },
            };
            self.bag
                .write(pose_topic, "geometry_msgs/msg/PoseStamped", ns, &pose)?;
            let wrench = WrenchStamped {
                header: header.clone(),
                wrench: Wrench {
                    force: v3(&t.wrench.force),
                    torque: v3(&t.wrench.torque),
                },
            };
            self.bag
                .write(wrench_topic, "geometry_msgs/msg/WrenchStamped", ns, &wrench)?;
        }
        if self.steps.is_multiple_of(self.o.every) {
            self.frame(sim, Some(r), wall_s)?;
        }
        Ok(())
    }

    /// The cloud, the state and the tools' TF at the simulation's time.
    fn frame(
        &mut self,
        sim: &Simulation,
        r: Option<&SimReport>,
        wall_s: f64,
    ) -> anyhow::Result<()> {
        let s = sim.solver();
        let ns = self.stamp_ns(s.time());
        let header = Header {
            stamp: time_of(ns),
            frame_id: self.o.frame_id.clone(),
        };
        let f = s.fluid();
        let cloud = pack_cloud(
            header.clone(),
            &f.pos,
            &f.vel,
            &f.density,
            &self.o.cloud_fields,
        );
        let names = &self.o.topics;
        self.bag
            .write(&names.particles, "sensor_msgs/msg/PointCloud2", ns, &cloud)?;
        let step = r.map_or_else(|| s.report(), |r| r.step.clone());
        let state = FluidState {
            header: header.clone(),
            count: step.particles as u32,
            target_count: sim.target_count() as u32,
            kernel_radius: step.h,
            stiffness: step.stiffness,
            kinetic_energy: step.kinetic_energy,
            sum_v2: step.sum_v2,
            density_error_mean_pct: step.density_error_mean_pct,
            density_error_max_pct: step.density_error_max_pct,
            compute_time: r.map_or(0.0, |r| r.compute_time_s),
            real_time_factor: if wall_s > 0.0 { s.time() / wall_s } else { 0.0 },
            transition_progress: sim.transition_progress(),
            sim_time: s.time(),
            // offline runs have no deadline
            deadline_misses: 0,
        };
        self.bag
            .write(&names.state, "adaptive_sph/msg/FluidState", ns, &state)?;
        let transforms: Vec<TransformStamped> = s
            .tools()
            .iter()
            .zip(&names.frames)
            .map(|(t, frame)| TransformStamped {
                header: header.clone(),
                child_frame_id: frame.clone(),
                transform: Transform {
                    translation: v3(&t.pose.translation.vector),
                    rotation: quat(&t.pose.rotation),
                },
            })
            .collect();
        if !transforms.is_empty() {
            self.bag.write(
                &names.tf,
                "tf2_msgs/msg/TFMessage",
                ns,
                &TfMessage { transforms },
            )?;
        }
        Ok(())
    }

    /// Closes the bag; returns the messages written.
    pub fn finish(self) -> anyhow::Result<u64> {
        self.bag.finish()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn schemas_list_each_dependency_once_after_the_main_definition() {
        for (name, text) in schemas() {
            let parts: Vec<&str> = text.split(&"=".repeat(80)).collect();
            let deps: Vec<&str> = parts[1..]
                .iter()
                .map(|p| p.lines().nth(1).unwrap_or(""))
                .collect();
            let mut uniq = deps.clone();
            uniq.sort();
            uniq.dedup();
            assert_eq!(uniq.len(), deps.len(), "{name}: {deps:?}");
            assert!(
                deps.iter().all(|d| d.starts_with("MSG: ")),
                "{name}: {deps:?}"
            );
            // every message with a header carries Header and Time
            if text.contains("std_msgs/Header header") {
                assert!(deps.contains(&"MSG: std_msgs/Header"), "{name}");
                assert!(deps.contains(&"MSG: builtin_interfaces/Time"), "{name}");
            }
        }
    }

    #[test]
    fn stamps_split_into_seconds_and_nanoseconds() {
        let t = time_of(1_700_000_000_123_456_789);
        assert_eq!((t.sec, t.nanosec), (1_700_000_000, 123_456_789));
    }
}
