//! The node's topics: names, QoS, and every publisher and subscription,
//! made in one constructor (its services are `super::super::services`).

use anyhow::anyhow;
use ros2_client::{
    qos::{Durability, History, Reliability, WhenFull},
    MessageTypeName, Name, Node, Publisher, QosProfile, Subscription,
};
use ros2_interfaces_jazzy_serde as m;
use serde::Serialize;

use m::diagnostic_msgs::msg::DiagnosticArray;
use m::geometry_msgs::msg::{PoseStamped, TransformStamped, WrenchStamped};
use m::std_msgs::msg::{Float64, UInt32};

use super::super::deadman::DeadMan;
use super::super::msgs::{
    FluidState, PointCloud2Fast, ToolState, FLUID_STATE_TYPE, TOOL_STATE_TYPE,
};
use super::super::names::{split_name, NameResolver};
use super::super::pose::PoseIntake;
use crate::Scene;

fn topic_name(r: &NameResolver, name: &str) -> anyhow::Result<Name> {
    let abs = r.resolve(name);
    let (dir, base) = split_name(&abs);
    Name::new(&dir, &base).map_err(|e| anyhow!("bad topic name {abs}: {e:?}"))
}

fn reliable(depth: usize) -> QosProfile {
    QosProfile::publisher_default()
        .reliability(Reliability::Reliable {
            when_full: WhenFull::DEFAULT,
        })
        .durability(Durability::Volatile)
        .history(History::KeepLast { depth })
}

/// QoS of `~/particles`: best effort keep-last-1, or reliable keep-last-1
/// that never blocks the node (a full queue drops the frame).
pub fn cloud_qos(reliable_cloud: bool) -> QosProfile {
    if reliable_cloud {
        QosProfile::publisher_default()
            .reliability(Reliability::Reliable {
                when_full: WhenFull::Fail,
            })
            .durability(Durability::Volatile)
            .history(History::KeepLast { depth: 1 })
    } else {
        QosProfile::subscription_default()
            .reliability(Reliability::BestEffort)
            .durability(Durability::Volatile)
            .history(History::KeepLast { depth: 1 })
    }
}

/// tf2_msgs/msg/TFMessage (the interface crate has no tf2_msgs).
#[derive(Debug, Clone, Serialize, serde::Deserialize)]
pub struct TfMessage {
    pub transforms: Vec<TransformStamped>,
}
impl ros2_client::Message for TfMessage {}

/// One tool's pose input, with the state that judges its poses (intake
/// checks, dead-man); served by its own thread (`haptic_io`).
pub(super) struct ToolIn {
    pub name: String,
    pub pose_sub: Subscription<PoseStamped>,
    pub intake: PoseIntake,
    pub deadman: DeadMan,
}

/// One tool's per-step output: its wrench (tool frame) and state.
pub(super) struct ToolOut {
    /// Its TF child frame and the frame of its wrench.
    pub frame: String,
    pub wrench_pub: Publisher<WrenchStamped>,
    pub state_pub: Publisher<ToolState>,
}

/// Writer history of the wrenches and tool states: ROS 2's sensor-data
/// depth (`rmw_qos_profile_sensor_data`, keep last 5). rustdds sends from
/// its event-loop thread and trims a best-effort writer's buffer to this
/// depth on each write, so with depth 1 a step's sample that thread had not
/// sent before the next step's write was lost unsent (docs/haptics.md).
pub const WRENCH_DEPTH: usize = 5;

/// QoS of the wrenches and tool states: best effort (the sensor-data
/// convention; reliable subscribers do not match it), or reliable that
/// never blocks (a full queue drops the sample); keep last [`WRENCH_DEPTH`].
pub fn wrench_qos(reliable: bool) -> QosProfile {
    cloud_qos(reliable).history(History::KeepLast {
        depth: WRENCH_DEPTH,
    })
}

/// Every topic endpoint the node makes itself (rosout is ros2-client's,
/// the services are `services`').
pub(super) struct Endpoints {
    pub cloud: Publisher<PointCloud2Fast>,
    pub count: Publisher<UInt32>,
    pub h: Publisher<Float64>,
    pub beta: Publisher<Float64>,
    pub ke: Publisher<Float64>,
    pub state: Publisher<FluidState>,
    pub diag: Publisher<DiagnosticArray>,
    pub tf: Publisher<TfMessage>,
    /// One per scene tool, in the scene's order (the simulation's tool
    /// index); moved to the haptic threads when the node is up.
    pub tools_in: Vec<ToolIn>,
    pub tools_out: Vec<ToolOut>,
    /// Each tool's TF child frame, in the same order.
    pub tool_frames: Vec<String>,
    /// The node's bag, when `record` is set.
    pub record: Option<super::record::Recording>,
}

/// A topic of `node` by its unresolved name.
fn topic(
    node: &mut Node,
    r: &NameResolver,
    name: &str,
    (pkg, ty): (&str, &str),
    qos: &QosProfile,
) -> anyhow::Result<rustdds::Topic> {
    node.create_topic(&topic_name(r, name)?, MessageTypeName::new(pkg, ty), qos)
        .map_err(|e| anyhow!("topic {name}: {e:?}"))
}

fn publisher<M: Serialize>(
    node: &mut Node,
    r: &NameResolver,
    name: &str,
    ty: (&str, &str),
    qos: &QosProfile,
) -> anyhow::Result<Publisher<M>> {
    let topic = topic(node, r, name, ty, qos)?;
    node.create_publisher::<M>(&topic, Some(qos.clone()))
        .map_err(|e| anyhow!("publisher {name}: {e:?}"))
}

impl Endpoints {
    /// Creates them in the order the node has always announced them:
    /// the cloud, the scalars, state, diagnostics, TF, each tool's pose,
    /// wrench and state.
    pub fn new(
        node: &mut Node,
        r: &NameResolver,
        scene: &Scene,
        reliable_cloud: bool,
        reliable_wrench: bool,
    ) -> anyhow::Result<Endpoints> {
        let r10 = reliable(10);
        let cq = cloud_qos(reliable_cloud);
        let cloud = publisher(node, r, "~/particles", ("sensor_msgs", "PointCloud2"), &cq)?;
        let count = publisher(node, r, "~/particle_count", ("std_msgs", "UInt32"), &r10)?;
        let h = publisher(node, r, "~/kernel_radius", ("std_msgs", "Float64"), &r10)?;
        let beta = publisher(node, r, "~/stiffness", ("std_msgs", "Float64"), &r10)?;
        let ke = publisher(node, r, "~/kinetic_energy", ("std_msgs", "Float64"), &r10)?;
        let state = publisher(node, r, "~/state", FLUID_STATE_TYPE, &r10)?;
        let diag = publisher(
            node,
            r,
            "/diagnostics",
            ("diagnostic_msgs", "DiagnosticArray"),
            &r10,
        )?;
        let tf = publisher(node, r, "/tf", ("tf2_msgs", "TFMessage"), &reliable(100))?;
        let pose_qos = QosProfile::subscription_default()
            .reliability(Reliability::BestEffort)
            .durability(Durability::Volatile)
            .history(History::KeepLast { depth: 10 });
        let wq = wrench_qos(reliable_wrench);
        let (mut tools_in, mut tools_out, mut tool_frames) = (Vec::new(), Vec::new(), Vec::new());
        for spec in &scene.tools {
            let pose_topic = topic(
                node,
                r,
                &format!("~/tools/{}/pose", spec.name),
                ("geometry_msgs", "PoseStamped"),
                &pose_qos,
            )?;
            let pose_sub = node
                .create_subscription::<PoseStamped>(&pose_topic, Some(pose_qos.clone()))
                .map_err(|e| anyhow!("pose subscription: {e:?}"))?;
            let wrench_pub = publisher(
                node,
                r,
                &format!("~/tools/{}/wrench", spec.name),
                ("geometry_msgs", "WrenchStamped"),
                &wq,
            )?;
            let state_pub = publisher(
                node,
                r,
                &format!("~/tools/{}/state", spec.name),
                TOOL_STATE_TYPE,
                &wq,
            )?;
            let frame = super::super::bag::tool_frame(r.node_name(), &spec.name);
            tools_in.push(ToolIn {
                name: spec.name.clone(),
                pose_sub,
                intake: PoseIntake::default(),
                deadman: DeadMan::default(),
            });
            tools_out.push(ToolOut {
                frame: frame.clone(),
                wrench_pub,
                state_pub,
            });
            tool_frames.push(frame);
        }
        Ok(Endpoints {
            cloud,
            count,
            h,
            beta,
            ke,
            state,
            diag,
            tf,
            tools_in,
            tools_out,
            tool_frames,
            record: None,
        })
    }

    /// Drops them in the node's shutdown order: the tools, then the
    /// publishers in the order they were made.
    pub fn close(self) {
        drop(self.tools_in);
        drop(self.tools_out);
        drop(self.record);
        drop((
            self.cloud, self.count, self.h, self.beta, self.ke, self.state, self.diag, self.tf,
        ));
    }
}
