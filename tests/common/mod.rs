//! The DDS harness of the node tests (tests/ros_node.rs, ros_bad_input.rs,
//! ros_faults.rs, ros_security.rs): the test scene, the node on a thread of
//! the test, a ros2-client peer on loopback, QoS, endpoints, parameter
//! service calls and waiting.
// Each test file compiles its own copy of this module and uses a part of it.
#![allow(dead_code)]

use std::net::Ipv4Addr;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

use adaptive_sph::ros::args::{parse_args, DiscoveryRange};
use adaptive_sph::ros::msgs::{FluidState, PointCloud2Fast, FLUID_STATE_TYPE};
use adaptive_sph::ros::node::TfMessage;
use adaptive_sph::ros::NodeConfig;
use adaptive_sph::Scene;
use ros2_client::parameters::raw;
use ros2_client::qos::{Durability, History, Reliability, WhenFull};
use ros2_client::rcl_interfaces::{
    GetParametersRequest, GetParametersResponse, SetParametersRequest, SetParametersResponse,
};
use ros2_client::{
    Client, Context, Message, MessageTypeName, Name, Node, NodeName, NodeOptions, ParameterValue,
    Publisher, QosProfile, ServiceMapping, ServiceTypeName,
};
use ros2_interfaces_jazzy_serde::builtin_interfaces::msg::Time;
use ros2_interfaces_jazzy_serde::diagnostic_msgs::msg::DiagnosticArray;
use ros2_interfaces_jazzy_serde::geometry_msgs::msg::{Point, Pose, PoseStamped, Quaternion};
use ros2_interfaces_jazzy_serde::std_msgs::msg::Header;
use rustdds::DomainParticipantBuilder;

// ---------------------------------------------------------------- scene

/// Where the test scene puts the tool (its TF translation until a pose moves it).
pub const TOOL_START: [f64; 3] = [0.45, 0.15, 0.3];

/// The test tank: 500 particles (10 x 10 x 5) in a 0.6 x 0.3 x 0.4 m
/// container, with the sphere tool `stylus` above the fluid at
/// [`TOOL_START`]. `solver_extra` goes into the solver mapping (", key:
/// value"), `sections` (whole lines) before the seed. Panics unless the
/// scene parses.
pub fn tank_yaml(name: &str, solver_extra: &str, sections: &str) -> String {
    tank_yaml_spaced(name, 0.03, solver_extra, sections)
}

/// [`tank_yaml`] at particle spacing `spacing` [m] (0.05: 108 particles,
/// 6 x 6 x 3, and a step about a sixth of the 0.03 tank's).
pub fn tank_yaml_spaced(name: &str, spacing: f64, solver_extra: &str, sections: &str) -> String {
    let [x, y, z] = TOOL_START;
    let text = format!(
        "name: {name}\ncontainer: {{min: [0.0, 0.0, 0.0], max: [0.6, 0.3, 0.4]}}\n\
         fluid:\n  spacing: {spacing}\n  blocks:\n    - {{min: [0.0, 0.0, 0.0], max: [0.3, 0.3, 0.15]}}\n\
         solver: {{dt: 0.001, viscosity: 0.05{solver_extra}}}\n\
         tools:\n  - name: stylus\n    shape: {{type: sphere, radius: 0.05}}\n    position: [{x}, {y}, {z}]\n\
         {sections}seed: 1\n"
    );
    Scene::from_yaml(&text, name).expect("test scene parses");
    text
}

/// Writes `text` as `{stem}_{pid}.yaml` in the tests' temporary directory;
/// returns its path.
pub fn write_scene(stem: &str, text: &str) -> String {
    let path = std::path::Path::new(env!("CARGO_TARGET_TMPDIR"))
        .join(format!("{stem}_{}.yaml", std::process::id()));
    std::fs::write(&path, text).unwrap();
    path.to_string_lossy().into_owned()
}

// ---------------------------------------------------------------- the node on a thread

/// The node's configuration for a test: `argv` as on its command line,
/// domain `domain`, discovery on loopback only, no status line.
pub fn node_config(domain: u16, argv: &[&str]) -> NodeConfig {
    std::env::set_var("ROS_DISTRO", "jazzy");
    NodeConfig {
        cli: parse_args(argv).unwrap(),
        domain_id: domain,
        discovery: DiscoveryRange::Localhost,
        status_line: false,
    }
}

/// The node on a thread of this process; stopped and joined when dropped.
pub struct Running {
    stop: Arc<AtomicBool>,
    handle: Option<JoinHandle<anyhow::Result<()>>>,
    /// With a limit, the drop asserts that the shutdown takes less, and
    /// checks the node's result even when the test has panicked.
    shutdown_limit: Option<Duration>,
}

impl Running {
    /// Starts `node` (`ros::run` or `run_with_security` on a config) with
    /// the flag that stops it.
    pub fn spawn(
        node: impl FnOnce(Arc<AtomicBool>) -> anyhow::Result<()> + Send + 'static,
    ) -> Running {
        let stop = Arc::new(AtomicBool::new(false));
        let s = stop.clone();
        let handle = std::thread::spawn(move || node(s));
        Running {
            stop,
            handle: Some(handle),
            shutdown_limit: None,
        }
    }

    /// Asks the node to stop and leaves its thread, never joining it (a
    /// node stuck inside a dependency would hold the test forever).
    pub fn leak(mut self) {
        self.stop.store(true, Ordering::SeqCst);
        drop(self.handle.take());
    }

    pub fn with_shutdown_limit(mut self, limit: Duration) -> Running {
        self.shutdown_limit = Some(limit);
        self
    }
}

impl Drop for Running {
    fn drop(&mut self) {
        self.stop.store(true, Ordering::SeqCst);
        if let Some(h) = self.handle.take() {
            match self.shutdown_limit {
                Some(limit) => {
                    let t = Instant::now();
                    h.join().unwrap().unwrap();
                    assert!(t.elapsed() < limit, "shutdown took {:?}", t.elapsed());
                }
                None => {
                    let r = h.join();
                    if !std::thread::panicking() {
                        r.unwrap().unwrap();
                    }
                }
            }
        }
    }
}

// ---------------------------------------------------------------- the peer

/// A ros2-client node of the test, and the context that keeps it alive.
pub struct Peer {
    pub node: Node,
    _context: Context,
}

/// A participant builder on `domain` that uses loopback only.
pub fn loopback(domain: u16) -> DomainParticipantBuilder {
    DomainParticipantBuilder::new(domain).with_only_networks([Ipv4Addr::LOCALHOST])
}

/// Peer node `name` on the participant that `builder` makes.
pub fn peer_on(builder: DomainParticipantBuilder, name: &str) -> Peer {
    let dp = builder.build().expect("peer participant");
    let context = Context::from_domain_participant(dp).unwrap();
    let node = context
        .new_node(
            NodeName::new("/", name).unwrap(),
            NodeOptions::new().enable_rosout(false),
        )
        .unwrap();
    Peer {
        node,
        _context: context,
    }
}

/// Peer node `name` on loopback, without security.
pub fn peer(domain: u16, name: &str) -> Peer {
    peer_on(loopback(domain), name)
}

// ---------------------------------------------------------------- QoS

pub fn reliable(depth: usize) -> QosProfile {
    QosProfile::publisher_default()
        .reliability(Reliability::Reliable {
            when_full: WhenFull::DEFAULT,
        })
        .durability(Durability::Volatile)
        .history(History::KeepLast { depth })
}

pub fn best_effort(depth: usize) -> QosProfile {
    QosProfile::subscription_default()
        .reliability(Reliability::BestEffort)
        .durability(Durability::Volatile)
        .history(History::KeepLast { depth })
}

// ---------------------------------------------------------------- topics

pub type Sub<M> = ros2_client::Subscription<M>;

/// Topic `dir`/`base` of type `pkg`/`ty`; the error as text.
fn topic(
    p: &Peer,
    (dir, base): (&str, &str),
    (pkg, ty): (&str, &str),
    qos: &QosProfile,
) -> Result<rustdds::Topic, String> {
    p.node
        .create_topic(
            &Name::new(dir, base).unwrap(),
            MessageTypeName::new(pkg, ty),
            qos,
        )
        .map_err(|e| format!("{e:?}"))
}

/// A subscription of `topic` of type `ty`; the error as text.
pub fn try_subscribe<M: Message + 'static>(
    p: &mut Peer,
    topic: (&str, &str),
    ty: (&str, &str),
    qos: QosProfile,
) -> Result<Sub<M>, String> {
    let t = self::topic(p, topic, ty, &qos)?;
    p.node
        .create_subscription::<M>(&t, Some(qos))
        .map_err(|e| format!("{e:?}"))
}

pub fn subscribe<M: Message + 'static>(
    p: &mut Peer,
    topic: (&str, &str),
    ty: (&str, &str),
    qos: QosProfile,
) -> Sub<M> {
    try_subscribe(p, topic, ty, qos).unwrap()
}

/// A publisher on `topic` of type `ty`; the error as text.
pub fn try_publisher<M: Message + 'static>(
    p: &mut Peer,
    topic: (&str, &str),
    ty: (&str, &str),
    qos: QosProfile,
) -> Result<Publisher<M>, String> {
    let t = self::topic(p, topic, ty, &qos)?;
    p.node
        .create_publisher::<M>(&t, Some(qos))
        .map_err(|e| format!("{e:?}"))
}

pub fn publisher<M: Message + 'static>(
    p: &mut Peer,
    topic: (&str, &str),
    ty: (&str, &str),
    qos: QosProfile,
) -> Publisher<M> {
    try_publisher(p, topic, ty, qos).unwrap()
}

/// `~/particles`, best effort keep-last-1.
pub fn try_cloud_sub(p: &mut Peer) -> Result<Sub<PointCloud2Fast>, String> {
    try_subscribe(
        p,
        ("/adaptive_sph", "particles"),
        ("sensor_msgs", "PointCloud2"),
        best_effort(1),
    )
}

pub fn cloud_sub(p: &mut Peer) -> Sub<PointCloud2Fast> {
    try_cloud_sub(p).unwrap()
}

pub fn state_sub(p: &mut Peer, qos: QosProfile) -> Sub<FluidState> {
    subscribe(p, ("/adaptive_sph", "state"), FLUID_STATE_TYPE, qos)
}

pub fn diag_sub(p: &mut Peer, qos: QosProfile) -> Sub<DiagnosticArray> {
    subscribe(
        p,
        ("/", "diagnostics"),
        ("diagnostic_msgs", "DiagnosticArray"),
        qos,
    )
}

pub fn tf_sub(p: &mut Peer, qos: QosProfile) -> Sub<TfMessage> {
    subscribe(p, ("/", "tf"), ("tf2_msgs", "TFMessage"), qos)
}

/// The stylus's pose topic.
pub const STYLUS_POSE: (&str, &str) = ("/adaptive_sph/tools/stylus", "pose");
pub const POSE_TYPE: (&str, &str) = ("geometry_msgs", "PoseStamped");

pub fn try_pose_pub(p: &mut Peer, qos: QosProfile) -> Result<Publisher<PoseStamped>, String> {
    try_publisher(p, STYLUS_POSE, POSE_TYPE, qos)
}

pub fn pose_pub(p: &mut Peer, qos: QosProfile) -> Publisher<PoseStamped> {
    try_pose_pub(p, qos).unwrap()
}

/// The unit quaternion (x, y, z, w).
pub const UNIT: [f64; 4] = [0.0, 0.0, 0.0, 1.0];

/// A pose in frame `world`: position, quaternion (x, y, z, w) and stamp
/// (sec, nanosec).
pub fn pose(x: f64, y: f64, z: f64, q: [f64; 4], stamp: (i32, u32)) -> PoseStamped {
    PoseStamped {
        header: Header {
            stamp: Time {
                sec: stamp.0,
                nanosec: stamp.1,
            },
            frame_id: "world".into(),
        },
        pose: Pose {
            position: Point { x, y, z },
            orientation: Quaternion {
                x: q[0],
                y: q[1],
                z: q[2],
                w: q[3],
            },
        },
    }
}

// ---------------------------------------------------------------- diagnostics

/// The node's /diagnostics key/values, newest message.
pub struct Diag(pub Vec<(String, String)>);

impl Diag {
    pub fn get(&self, k: &str) -> String {
        self.0
            .iter()
            .find(|(key, _)| key == k)
            .map(|(_, v)| v.clone())
            .unwrap_or_else(|| panic!("no key {k} in {:?}", self.0))
    }
    pub fn n(&self, k: &str) -> u64 {
        self.get(k).parse().unwrap()
    }
}

/// The newest diagnostics received at least 1.1 s (one diagnostics period
/// and latency) after now, so that they count everything sent before now.
pub fn diag_after_now(s: &ros2_client::Subscription<DiagnosticArray>) -> Diag {
    let t = Instant::now() + Duration::from_millis(1100);
    wait_for(Duration::from_secs(12), || {
        let msgs = drain(s);
        if Instant::now() < t {
            return None;
        }
        msgs.into_iter()
            .next_back()
            .and_then(|d| d.status.into_iter().next())
            .map(|st| Diag(st.values.into_iter().map(|kv| (kv.key, kv.value)).collect()))
    })
    .expect("diagnostics")
}

// ---------------------------------------------------------------- waiting

/// Polls `f` every 5 ms until it gives a value or `timeout` passes.
pub fn wait_for<T>(timeout: Duration, mut f: impl FnMut() -> Option<T>) -> Option<T> {
    let end = Instant::now() + timeout;
    while Instant::now() < end {
        if let Some(v) = f() {
            return Some(v);
        }
        std::thread::sleep(Duration::from_millis(5));
    }
    None
}

/// Every sample `s` holds now, oldest first.
pub fn drain<M: Message + 'static>(s: &Sub<M>) -> Vec<M> {
    let mut v = Vec::new();
    while let Ok(Some((m, _))) = s.take() {
        v.push(m);
    }
    v
}

/// The newest sample, once there is one within `timeout`.
pub fn latest<M: Message + 'static>(s: &Sub<M>, timeout: Duration) -> Option<M> {
    wait_for(timeout, || drain(s).pop())
}

// ---------------------------------------------------------------- parameter services

pub type GetClient = Client<GetParametersRequest, GetParametersResponse>;
pub type SetClient = Client<SetParametersRequest, SetParametersResponse>;

/// A client of the node's service `name` of type `pkg/srv/ty`, in wire
/// form `mapping` (ros2-client's Enhanced: the bare form of rmw_fastrtps;
/// Cyclone: rmw_cyclonedds' request header first), reliable keep-last-1;
/// the error as text.
pub fn try_service_client<Req: Message + Clone + 'static, Resp: Message + 'static>(
    p: &mut Peer,
    mapping: ServiceMapping,
    name: &str,
    (pkg, ty): (&str, &str),
) -> Result<Client<Req, Resp>, String> {
    let qos = reliable(1);
    p.node
        .create_client::<Req, Resp>(
            mapping,
            &Name::new("/adaptive_sph", name).unwrap(),
            &ServiceTypeName::new(pkg, ty),
            qos.clone(),
            qos,
        )
        .map_err(|e| format!("{e:?}"))
}

/// [`try_service_client`] of parameter service `name` (rcl_interfaces type
/// `ty`) in the Fast DDS form.
pub fn try_param_client<Req: Message + Clone + 'static, Resp: Message + 'static>(
    p: &mut Peer,
    name: &str,
    ty: &str,
) -> Result<Client<Req, Resp>, String> {
    try_service_client(p, ServiceMapping::Enhanced, name, ("rcl_interfaces", ty))
}

pub fn param_client<Req: Message + Clone + 'static, Resp: Message + 'static>(
    p: &mut Peer,
    name: &str,
    ty: &str,
) -> Client<Req, Resp> {
    try_param_client(p, name, ty).unwrap()
}

pub fn try_get_client(p: &mut Peer) -> Result<GetClient, String> {
    try_param_client(p, "get_parameters", "GetParameters")
}

pub fn try_set_client(p: &mut Peer) -> Result<SetClient, String> {
    try_param_client(p, "set_parameters", "SetParameters")
}

pub fn get_client(p: &mut Peer) -> GetClient {
    try_get_client(p).unwrap()
}

pub fn set_client(p: &mut Peer) -> SetClient {
    try_set_client(p).unwrap()
}

/// Sends `req` (again every 0.7 s) until a reply comes or `timeout` passes.
pub fn try_call<Req: Message + Clone + 'static, Resp: Message + 'static>(
    c: &Client<Req, Resp>,
    req: Req,
    timeout: Duration,
) -> Option<Resp> {
    let end = Instant::now() + timeout;
    while Instant::now() < end {
        if let Ok(id) = c.send_request(req.clone()) {
            let got = wait_for(Duration::from_millis(700), || match c.receive_response() {
                Ok(Some((rid, r))) if rid == id => Some(r),
                _ => None,
            });
            if got.is_some() {
                return got;
            }
        }
    }
    None
}

/// [`try_call`] for 20 s; panics without a reply.
pub fn call<Req: Message + Clone + 'static, Resp: Message + 'static>(
    c: &Client<Req, Resp>,
    req: Req,
) -> Resp {
    try_call(c, req, Duration::from_secs(20)).unwrap_or_else(|| panic!("no service reply"))
}

pub fn set_request(ps: &[(&str, ParameterValue)]) -> SetParametersRequest {
    SetParametersRequest {
        parameter: ps
            .iter()
            .map(|(n, v)| raw::Parameter {
                name: n.to_string(),
                value: v.clone().into(),
            })
            .collect(),
    }
}

/// The values of `names` (NotSet for an unknown one).
pub fn get_params(c: &GetClient, names: &[&str]) -> Vec<ParameterValue> {
    call(
        c,
        GetParametersRequest {
            names: names.iter().map(|s| s.to_string()).collect(),
        },
    )
    .values
    .into_iter()
    .map(Into::into)
    .collect()
}
