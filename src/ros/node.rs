//! The DDS side: participant, node, endpoints, the service layer, the I/O
//! loop (conversion and publish scheduling) and shutdown.
//! [`run_with_security`] starts the parts in order; the submodules are the
//! parts.

use std::net::Ipv4Addr;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::mpsc;
use std::sync::{Arc, Mutex};
use std::thread::JoinHandle;
use std::time::Instant;

use anyhow::{anyhow, Context as _};
use ros2_client::{Context, Node, NodeName, NodeOptions};
use ros2_interfaces_jazzy_serde as m;
use rustdds::DomainParticipantBuilder;
use serde::Serialize;

use m::builtin_interfaces::msg::Time;
use m::diagnostic_msgs::msg::{DiagnosticArray, DiagnosticStatus, KeyValue};
use m::geometry_msgs::msg::{Point, Pose, Quaternion, Twist, Vector3, Wrench, WrenchStamped};
use m::rcl_interfaces::msg::ParameterEvent;
use m::std_msgs::msg::{Float64, Header, UInt32};
use m::std_srvs::srv::TriggerResponse;

use super::args::{self, CliArgs, DiscoveryRange};
use super::cloud::{pack_cloud, CloudField};
use super::msgs::{FluidState, ToolState};
use super::names::NameResolver;
use super::security;
use super::services;
use crate::live::params::{self, NodeParams};
use crate::live::sim_thread::{self, Command, Shared};
use crate::Scene;

/// Logs to the log crate and to rosout at level `$lvl`. A macro, as
/// rosout! is, so that rosout records the line it is said on; defined
/// before the submodules so that they can use it.
macro_rules! say {
    ($node:expr, $lvl:ident, $($arg:tt)+) => {{
        use ros2_client::ros2::LogLevel;
        let text = format!($($arg)+);
        match LogLevel::$lvl {
            LogLevel::Error | LogLevel::Fatal => log::error!("{text}"),
            LogLevel::Warn => log::warn!("{text}"),
            LogLevel::Debug => log::debug!("{text}"),
            _ => log::info!("{text}"),
        }
        // `$node` is a Node or a &Node
        let node: &ros2_client::Node = &$node;
        ros2_client::rosout!(*node, LogLevel::$lvl, "{}", text);
    }};
}

mod diagnostics;
mod endpoints;
mod haptic_io;
mod io_loop;
mod publish;
mod record;

use endpoints::Endpoints;
pub use endpoints::{cloud_qos, TfMessage};
use haptic_io::{PoseShared, PoseWiring};
use io_loop::Wiring;

/// Default node name.
pub const NODE_NAME: &str = "adaptive_sph";

/// Everything `run` needs; built from the command line and the environment.
#[derive(Debug, Clone)]
pub struct NodeConfig {
    pub cli: CliArgs,
    pub domain_id: u16,
    pub discovery: DiscoveryRange,
    /// Print the one-line status every second.
    pub status_line: bool,
}

impl NodeConfig {
    /// From `std::env::args` (without the program name) and the ROS variables.
    pub fn from_args_and_env<S: AsRef<str>>(
        argv: &[S],
    ) -> Result<(NodeConfig, Vec<String>), String> {
        let cli = args::parse_args(argv)?;
        let env = |k: &str| std::env::var(k).ok();
        let domain_id = args::domain_id(env("ROS_DOMAIN_ID").as_deref())?;
        let (discovery, warn) = args::discovery_range(
            env("ROS_AUTOMATIC_DISCOVERY_RANGE").as_deref(),
            env("ROS_LOCALHOST_ONLY").as_deref(),
        )?;
        Ok((
            NodeConfig {
                cli,
                domain_id,
                discovery,
                status_line: true,
            },
            warn.into_iter().collect(),
        ))
    }
}

/// CDR little-endian payload with its 4-byte encapsulation header, as on the wire.
pub fn cdr_le<T: Serialize>(v: &T) -> Vec<u8> {
    let mut out = vec![0x00, 0x01, 0x00, 0x00];
    rustdds::serialization::to_writer_with_rep_id(
        &mut out,
        v,
        rustdds::RepresentationIdentifier::CDR_LE,
    )
    .expect("CDR serialisation");
    out
}

/// Loads the scene and the parameter set from the command line, params files
/// and `-p` overrides (in that order; later wins). Returns warnings too.
pub fn startup_params(
    cli: &CliArgs,
    fqn: &str,
) -> anyhow::Result<(Scene, NodeParams, Vec<String>)> {
    // (name, value, where it was given)
    let mut overrides = Vec::new();
    for f in &cli.params_files {
        let text =
            std::fs::read_to_string(f).with_context(|| format!("cannot read params file {f}"))?;
        overrides.extend(
            args::parse_params_file(&text, fqn)
                .map_err(|e| anyhow!("params file {f}: {e}"))?
                .into_iter()
                .map(|(n, v)| (n, v, format!("params file {f}"))),
        );
    }
    overrides.extend(
        cli.params
            .iter()
            .map(|(n, v)| (n.clone(), v.clone(), format!("-p {n}"))),
    );
    let scene_arg = match &cli.scene {
        Some(s) => s.clone(),
        None => overrides
            .iter()
            .rev()
            .find_map(|(n, v, _)| match (n.as_str(), v) {
                ("scene", params::ParamValue::String(s)) => Some(s.clone()),
                _ => None,
            })
            .unwrap_or_else(|| "default".to_string()),
    };
    let scene = Scene::load(&scene_arg).map_err(|e| anyhow!("{e}"))?;
    let mut p = NodeParams::from_scene(&scene, &scene_arg);
    let mut warnings = Vec::new();
    for (name, value, source) in &overrides {
        if name == "scene" {
            continue;
        }
        if params::info(name).is_none() && name != "use_sim_time" {
            warnings.push(format!("{source}: ignoring unknown parameter `{name}`"));
            continue;
        }
        if name == "use_sim_time" {
            continue;
        }
        p = p
            .with_override(name, value)
            .map_err(|e| anyhow!("{source}: parameter `{name}`: {e}"))?;
    }
    Ok((scene, p, warnings))
}

/// Writes sample CDR payloads of every published type (for layout checks).
pub fn dump_cdr(dir: &str) -> anyhow::Result<()> {
    std::fs::create_dir_all(dir)?;
    let hdr = Header {
        stamp: Time {
            sec: 1_700_000_000,
            nanosec: 123_456_789,
        },
        frame_id: "world".into(),
    };
    let w = |name: &str, bytes: Vec<u8>| std::fs::write(format!("{dir}/{name}.cdr"), bytes);
    let pos = vec![
        nalgebra::Vector3::new(0.1, 0.2, 0.3),
        nalgebra::Vector3::new(0.4, 0.5, 0.6),
    ];
    let vel = vec![nalgebra::Vector3::new(1.0, 0.0, 0.0); 2];
    let cloud = pack_cloud(
        hdr.clone(),
        &pos,
        &vel,
        &[1000.0, 1001.0],
        &[CloudField::Speed, CloudField::Density],
    );
    w("PointCloud2", cdr_le(&cloud))?;
    w("UInt32", cdr_le(&UInt32 { data: 4000 }))?;
    w("Float64", cdr_le(&Float64 { data: 0.06 }))?;
    let st = FluidState {
        header: hdr.clone(),
        count: 4000,
        target_count: 3000,
        kernel_radius: 0.06,
        stiffness: 50_000.0,
        kinetic_energy: 1.5,
        sum_v2: 2.5,
        density_error_mean_pct: 0.5,
        density_error_max_pct: 2.0,
        compute_time: 0.0008,
        real_time_factor: 0.99,
        transition_progress: 0.25,
        sim_time: 12.5,
        deadline_misses: 3,
    };
    w("FluidState", cdr_le(&st))?;
    w(
        "DiagnosticArray",
        cdr_le(&DiagnosticArray {
            header: hdr.clone(),
            status: vec![DiagnosticStatus {
                level: DiagnosticStatus::WARN,
                name: "adaptive_sph: simulation".into(),
                message: "behind real time".into(),
                hardware_id: "adaptive_sph".into(),
                values: vec![KeyValue {
                    key: "particles".into(),
                    value: "4000".into(),
                }],
            }],
        }),
    )?;
    w(
        "WrenchStamped",
        cdr_le(&WrenchStamped {
            header: hdr.clone(),
            wrench: Wrench {
                force: Vector3 {
                    x: 1.0,
                    y: -2.0,
                    z: 3.0,
                },
                torque: Vector3 {
                    x: 0.1,
                    y: 0.2,
                    z: -0.3,
                },
            },
        }),
    )?;
    let v = |x: f64, y: f64, z: f64| Vector3 { x, y, z };
    w(
        "ToolState",
        cdr_le(&ToolState {
            header: hdr.clone(),
            step: 12_345,
            sim_time: 12.345,
            pose_stamp: Time {
                sec: 1_700_000_000,
                nanosec: 100_000_000,
            },
            pose: Pose {
                position: Point {
                    x: 0.2,
                    y: 0.2,
                    z: 0.3,
                },
                orientation: Quaternion {
                    x: 0.0,
                    y: 0.0,
                    z: 0.0,
                    w: 1.0,
                },
            },
            twist: Twist {
                linear: v(0.1, 0.0, 0.0),
                angular: v(0.0, 0.0, 0.5),
            },
            wrench: Wrench {
                force: v(1.0, -2.0, 3.0),
                torque: v(0.1, 0.2, -0.3),
            },
            wrench_filtered: Wrench {
                force: v(0.9, -1.9, 2.9),
                torque: v(0.1, 0.2, -0.3),
            },
            saturated: true,
            model_force: v(0.95, -1.95, 2.95),
            stiffness: [-100.0, 0.0, 0.0, 0.0, -100.0, 0.0, 0.0, 0.0, -250.0],
            damping: [-1.0, 0.0, 0.0, 0.0, -1.0, 0.0, 0.0, 0.0, -2.5],
            model_torque: v(0.05, -0.15, 0.25),
            // every entry distinct: a layout that moves one is seen
            torque_stiffness: [1.0, -2.0, 3.0, -4.0, 5.0, -6.0, 7.0, -8.0, 9.0],
            torque_damping: [0.01, 0.02, 0.03, 0.04, 0.05, 0.06, 0.07, 0.08, -0.09],
            model_valid: true,
        }),
    )?;
    w(
        "Trigger_Response",
        cdr_le(&TriggerResponse {
            success: true,
            message: "reset".into(),
        }),
    )?;
    Ok(())
}

/// Runs the node until `stop` is set. Returns after a clean shutdown.
/// DDS Security comes from the ROS_SECURITY_* variables and `--enclave`.
pub fn run(cfg: NodeConfig, stop: Arc<AtomicBool>) -> anyhow::Result<()> {
    let sec = security::from_env(cfg.cli.enclave.as_deref()).map_err(|e| anyhow!(e))?;
    run_with_security(cfg, &sec, stop)
}

/// [`run`] with the security configuration given instead of read from the
/// environment.
pub fn run_with_security(
    cfg: NodeConfig,
    sec: &security::Security,
    stop: Arc<AtomicBool>,
) -> anyhow::Result<()> {
    let sec_plan = security::plan(sec).map_err(|e| anyhow!(e))?;
    if let security::Plan::Plain { warning: Some(w) } = &sec_plan {
        log::warn!("{w}");
    }
    let resolver = NameResolver::new(NODE_NAME, &cfg.cli.remaps).map_err(|e| anyhow!(e))?;
    let fqn = resolver.fqn();
    let (scene, params0, warnings) = startup_params(&cfg.cli, &fqn)?;
    for w in &warnings {
        log::warn!("{w}");
    }
    let engine = sim_thread::build_engine(&scene, &params0)
        .map_err(|e| anyhow!("cannot start the scene: {e}"))?;
    // the bag opens before anything runs: a path that cannot be written stops the start
    let (recording, record_thread) = if params0.record.is_empty() {
        (None, None)
    } else {
        let (tx, h) = record::spawn(
            std::path::Path::new(&params0.record),
            params0.record_max_size_mb.saturating_mul(1_000_000),
        )
        .with_context(|| format!("record:={}", params0.record))?;
        log::info!(
            "recording to {} (files of {} MB)",
            params0.record,
            params0.record_max_size_mb
        );
        let topics = Arc::new(super::bag::Topics::new(&resolver, &scene));
        (Some(record::Recording { tx, topics }), Some(h))
    };
    if let Some(c) = engine.sim().calibration() {
        log::info!("{}", c.summary());
    }

    // ---- participant and context ----
    let context = open_context(&cfg, &sec_plan)?;

    // ---- parameters ----
    let hub = ParamHub::new(&params0);
    let (cmd_tx, cmd_rx) = mpsc::channel::<Command>();
    let (log_tx, log_rx) = mpsc::channel::<(log::Level, String)>();
    // rosout; the parameter services are ours (`services`): ros2-client's
    // own (on by default) would answer every request too, from an empty
    // parameter store
    let options = NodeOptions::new()
        .enable_rosout(true)
        .start_parameter_services(false);
    let node_name = NodeName::new(resolver.namespace(), resolver.node_name())
        .map_err(|e| anyhow!("node name: {e:?}"))?;
    let mut node = context
        .new_node(node_name, options)
        .map_err(|e| anyhow!("node: {e:?}"))?;

    // ---- endpoints ----
    let mut ep = Endpoints::new(
        &mut node,
        &resolver,
        &scene,
        params0.cloud_reliable,
        params0.wrench_reliable,
    )?;
    ep.record = recording.clone();

    // ---- spinner (discovery) ----
    let spinner = spawn_spinner(&mut node)?;

    // ---- the parameter services and ~/reset ----
    let servers = services::Servers::new(
        &context.domain_participant(),
        &fqn,
        &resolver.resolve("~/reset"),
    )?;
    let events = node
        .create_publisher::<ParameterEvent>(&context.get_parameter_events_topic(), None)
        .map_err(|e| anyhow!("/parameter_events: {e:?}"))?;
    let services_stop = Arc::new(AtomicBool::new(false));
    let services_thread = services::spawn(
        servers,
        hub.service_wiring(&cmd_tx, log_tx, events, &fqn),
        services_stop.clone(),
    )?;

    // ---- the haptic publisher, then the simulation thread ----
    let haptic_stop = Arc::new(AtomicBool::new(false));
    let (haptic_tx, wrench_thread) = haptic_io::spawn_publisher(
        std::mem::take(&mut ep.tools_out),
        hub.current.clone(),
        haptic_stop.clone(),
        recording.clone(),
    )?;
    let shared = Arc::new(Shared::default());
    *shared.haptic.lock().unwrap() = Some(haptic_tx);
    let sim = sim_thread::spawn(
        scene.clone(),
        params0.clone(),
        engine,
        shared.clone(),
        cmd_rx,
    )?;
    say!(
        node,
        Info,
        "{fqn} up: scene `{}` ({} particles, {} tools), domain {}, discovery {}, cloud {}",
        params0.scene,
        scene.particle_count(),
        scene.tools.len(),
        cfg.domain_id,
        cfg.discovery.name(),
        if params0.cloud_reliable {
            "reliable"
        } else {
            "best effort"
        }
    );
    // ---- pose threads ----
    let poses = Arc::new(Mutex::new(PoseShared::default()));
    let (hlog_tx, hlog_rx) = mpsc::channel();
    let pose_threads = haptic_io::spawn_pose_threads(
        std::mem::take(&mut ep.tools_in),
        &PoseWiring {
            cmd_tx: cmd_tx.clone(),
            log_tx: hlog_tx,
            shared: poses.clone(),
            current: hub.current.clone(),
            bounds: (scene.container.lo(), scene.container.hi()),
            stop: haptic_stop.clone(),
            record: recording,
        },
    )?;
    let mut up = Up {
        context,
        node,
        ep,
        spinner,
        services_stop,
        services_thread,
        shared,
        sim,
        haptic_stop,
        haptic_threads: pose_threads.into_iter().chain([wrench_thread]).collect(),
        record_thread,
    };

    // ---- I/O loop ----
    let wiring = Wiring {
        node: &up.node,
        ep: &mut up.ep,
        shared: &up.shared,
        log_rx: &log_rx,
        current: &hub.current,
        gate: &hub.gate,
        services: &hub.stats,
        fqn: &fqn,
        poses: &poses,
        haptic_log: &hlog_rx,
        status_line: cfg.status_line,
    };
    io_loop::run(wiring, &stop);

    // ---- shutdown ----
    up.shutdown(&fqn);
    Ok(())
}

/// The DDS participant (domain, discovery range and security of `cfg` and
/// `sec_plan`) and the ROS context on it.
fn open_context(cfg: &NodeConfig, sec_plan: &security::Plan) -> anyhow::Result<Context> {
    let mut builder = DomainParticipantBuilder::new(cfg.domain_id);
    match cfg.discovery {
        DiscoveryRange::Subnet => {}
        DiscoveryRange::Localhost => builder = builder.with_only_networks([Ipv4Addr::LOCALHOST]),
        DiscoveryRange::Off => {
            builder = builder
                .with_only_networks([Ipv4Addr::LOCALHOST])
                .same_host_loopback(false)
        }
    }
    let (builder, sec_summary) = security::apply(builder, sec_plan).map_err(|e| anyhow!(e))?;
    let participant = builder
        .build()
        .map_err(|e| anyhow!("DDS participant (security {sec_summary}): {e:?}"))?;
    log::info!("DDS security {sec_summary}");
    Context::from_domain_participant(participant).map_err(|e| anyhow!("ROS context: {e:?}"))
}

/// The parameter state the service thread shares with the I/O loop. Every
/// set goes through one ParamGate (all-or-nothing, atomic sets too).
struct ParamHub {
    gate: Arc<Mutex<params::ParamGate>>,
    /// The parameters in force, as the I/O loop reads them.
    current: Arc<Mutex<NodeParams>>,
    /// The service layer's counters, read for /diagnostics.
    stats: Arc<services::ServiceStats>,
}

impl ParamHub {
    fn new(params0: &NodeParams) -> ParamHub {
        ParamHub {
            gate: Arc::new(Mutex::new(params::ParamGate::new(params0.clone()))),
            current: Arc::new(Mutex::new(params0.clone())),
            stats: Arc::default(),
        }
    }

    /// The service layer's wiring: sets go through the gate, accepted ones
    /// to the simulation on `cmd_tx` and to the log through `log_tx` (the
    /// I/O loop owns the node).
    fn service_wiring(
        &self,
        cmd_tx: &mpsc::Sender<Command>,
        log_tx: mpsc::Sender<(log::Level, String)>,
        events: ros2_client::Publisher<ParameterEvent>,
        fqn: &str,
    ) -> services::Wiring {
        services::Wiring {
            gate: self.gate.clone(),
            current: self.current.clone(),
            cmd_tx: cmd_tx.clone(),
            log_tx,
            events,
            fqn: fqn.to_string(),
            stats: self.stats.clone(),
        }
    }
}

/// The spinner thread: it serves discovery and the ROS graph.
fn spawn_spinner(node: &mut Node) -> anyhow::Result<JoinHandle<()>> {
    let spinner = node.spinner().map_err(|e| anyhow!("spinner: {e:?}"))?;
    let spin_thread = std::thread::Builder::new()
        .name("ros_spinner".into())
        .spawn(move || {
            if let Err(e) = smol::block_on(spinner.spin()) {
                log::error!("spinner: {e:?}");
            }
        })?;
    Ok(spin_thread)
}

/// The node once it is up: what shutdown takes down.
struct Up {
    context: Context,
    node: Node,
    ep: Endpoints,
    spinner: JoinHandle<()>,
    services_stop: Arc<AtomicBool>,
    services_thread: JoinHandle<()>,
    shared: Arc<Shared>,
    sim: JoinHandle<()>,
    haptic_stop: Arc<AtomicBool>,
    /// The pose threads and the wrench publisher.
    haptic_threads: Vec<JoinHandle<()>>,
    /// The bag writer: it ends when the threads above and the endpoints
    /// (its senders) are gone.
    record_thread: Option<JoinHandle<record::RecordStats>>,
}

impl Up {
    /// The simulation thread, the haptic threads (with the tools'
    /// endpoints), the services, the other endpoints, the node (which stops the spinner),
    /// the context: in this order.
    fn shutdown(self, fqn: &str) {
        let t0 = Instant::now();
        say!(self.node, Info, "{fqn} shutting down");
        self.shared.stop.store(true, Ordering::SeqCst);
        let _ = self.sim.join();
        self.haptic_stop.store(true, Ordering::SeqCst);
        for h in self.haptic_threads {
            let _ = h.join();
        }
        self.services_stop.store(true, Ordering::SeqCst);
        let _ = self.services_thread.join();
        self.ep.close();
        if let Some(h) = self.record_thread {
            match h.join() {
                Ok(st) => {
                    let files: Vec<String> =
                        st.files.iter().map(|f| f.display().to_string()).collect();
                    log::info!(
                        "recorded {} messages in {} ({} dropped: the recorder was behind)",
                        st.messages,
                        files.join(", "),
                        st.dropped
                    );
                    if let Some(e) = st.error {
                        log::error!("the recording stopped early: {e}");
                    }
                }
                Err(_) => log::error!("the recorder thread panicked"),
            }
        }
        drop(self.node);
        let _ = self.spinner.join();
        drop(self.context);
        log::info!(
            "shutdown complete in {:.0} ms",
            t0.elapsed().as_secs_f64() * 1e3
        );
    }
}

/// Exits with a message (used by the binary for start-up errors).
pub fn fail(msg: impl std::fmt::Display) -> ! {
    eprintln!("adaptive_sph_node: {msg}");
    std::process::exit(2)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn startup_overrides_and_scene_choice() {
        let dir = std::env::temp_dir().join(format!("sph_params_{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let f = dir.join("p.yaml");
        std::fs::write(
            &f,
            "/**:\n  ros__parameters:\n    dt: 0.0005\n    scene: hydrostatic\n    bogus: 1\n",
        )
        .unwrap();
        let cli = args::parse_args(&[
            "--ros-args",
            "--params-file",
            f.to_str().unwrap(),
            "-p",
            "publish_rate:=10",
        ])
        .unwrap();
        let (scene, p, w) = startup_params(&cli, "/adaptive_sph").unwrap();
        assert_eq!(scene.name, "hydrostatic");
        assert_eq!(p.solver.dt, 0.0005);
        assert_eq!(p.publish_rate, 10.0);
        assert_eq!(w.len(), 1);
        let cli =
            args::parse_args(&["--scene", "default", "--ros-args", "-p", "dt:=-1.0"]).unwrap();
        assert!(startup_params(&cli, "/adaptive_sph")
            .unwrap_err()
            .to_string()
            .contains("dt"));
        let cli = args::parse_args(&["--scene", "no_such_scene"]).unwrap();
        assert!(startup_params(&cli, "/adaptive_sph").is_err());
    }
}

#[cfg(test)]
mod config_file_tests {
    use super::*;

    /// config/adaptive_sph.yaml holds every parameter at its default.
    #[test]
    fn shipped_yaml_is_all_defaults() {
        let text = include_str!("../../config/adaptive_sph.yaml");
        let vals = args::parse_params_file(text, "/adaptive_sph").unwrap();
        let d = NodeParams::from_scene(&Scene::default_scene(), "default");
        let names: Vec<&str> = vals.iter().map(|(n, _)| n.as_str()).collect();
        let expected: Vec<&str> = params::PARAMS.iter().map(|p| p.name).collect();
        assert_eq!(names, expected);
        for (name, v) in &vals {
            let want = d.values().into_iter().find(|(n, _)| n == name).unwrap().1;
            assert_eq!(*v, want, "{name}");
        }
    }
}
