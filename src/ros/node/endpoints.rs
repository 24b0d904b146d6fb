//! The node's topics and its reset service: names, QoS, and every
//! publisher and subscription, made in one constructor.

use anyhow::anyhow;
use ros2_client::{
    qos::{Durability, History, Reliability, WhenFull},
    MessageTypeName, Name, Node, Publisher, QosProfile, Server, ServiceMapping, ServiceTypeName,
    Subscription,
};
use ros2_interfaces_jazzy_serde as m;
use serde::Serialize;

use m::diagnostic_msgs::msg::DiagnosticArray;
use m::geometry_msgs::msg::{PoseStamped, TransformStamped, WrenchStamped};
use m::std_msgs::msg::{Float64, UInt32};
use m::std_srvs::srv::{TriggerRequest, TriggerResponse};

use super::super::deadman::DeadMan;
use super::super::msgs::{FluidState, PointCloud2Fast, FLUID_STATE_TYPE};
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

/// One tool's pose input and wrench output, with the state that judges its
/// poses (intake checks, dead-man).
pub(super) struct ToolIo {
    pub name: String,
    /// Its TF child frame and the frame of its wrench.
    pub frame: String,
    pub pose_sub: Subscription<PoseStamped>,
    pub wrench_pub: Publisher<WrenchStamped>,
    pub intake: PoseIntake,
    pub deadman: DeadMan,
}

/// Every endpoint the node makes itself (the parameter services and rosout
/// are ros2-client's).
pub(super) struct Endpoints {
    pub cloud: Publisher<PointCloud2Fast>,
    pub count: Publisher<UInt32>,
    pub h: Publisher<Float64>,
    pub beta: Publisher<Float64>,
    pub ke: Publisher<Float64>,
    pub state: Publisher<FluidState>,
    pub diag: Publisher<DiagnosticArray>,
    pub tf: Publisher<TfMessage>,
    /// One per scene tool, in the scene's order (the simulation's tool index).
    pub tools: Vec<ToolIo>,
    pub reset: Server<TriggerRequest, TriggerResponse>,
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
    /// the cloud, the scalars, state, diagnostics, TF, each tool's pose and
    /// wrench, the reset service.
    pub fn new(
        node: &mut Node,
        r: &NameResolver,
        scene: &Scene,
        reliable_cloud: bool,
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
        let mut tools = Vec::new();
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
                &r10,
            )?;
            tools.push(ToolIo {
                name: spec.name.clone(),
                frame: format!("{}_{}", r.node_name(), spec.name),
                pose_sub,
                wrench_pub,
                intake: PoseIntake::default(),
                deadman: DeadMan::default(),
            });
        }
        let reset = node
            .create_server::<TriggerRequest, TriggerResponse>(
                ServiceMapping::Enhanced,
                &topic_name(r, "~/reset")?,
                &ServiceTypeName::new("std_srvs", "Trigger"),
                r10.clone(),
                r10.clone(),
            )
            .map_err(|e| anyhow!("reset service: {e:?}"))?;
        Ok(Endpoints {
            cloud,
            count,
            h,
            beta,
            ke,
            state,
            diag,
            tf,
            tools,
            reset,
        })
    }

    /// Drops them in the node's shutdown order: the tools, the reset
    /// service, then the publishers in the order they were made.
    pub fn close(self) {
        drop(self.tools);
        drop(self.reset);
        drop((
            self.cloud, self.count, self.h, self.beta, self.ke, self.state, self.diag, self.tf,
        ));
    }
}
