//! The DDS side: participant, node, endpoints, parameter services, the I/O
//! loop (conversion and publish scheduling) and shutdown.

use std::net::Ipv4Addr;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::mpsc;
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use anyhow::{anyhow, Context as _};
use ros2_client::{ros2::LogLevel, rosout, Context, NodeName, NodeOptions, ParameterValue};
use ros2_interfaces_jazzy_serde as m;
use rustdds::DomainParticipantBuilder;
use serde::Serialize;

use m::builtin_interfaces::msg::Time;
use m::diagnostic_msgs::msg::{DiagnosticArray, DiagnosticStatus, KeyValue};
use m::geometry_msgs::msg::{
    Quaternion, Transform, TransformStamped, Vector3, Wrench, WrenchStamped,
};
use m::std_msgs::msg::{Float64, Header, UInt32};
use m::std_srvs::srv::TriggerResponse;

use super::args::{self, CliArgs, DiscoveryRange};
use super::cloud::{pack_cloud, CloudField};
use super::diag::{self, Health};
use super::msgs::FluidState;
use super::names::NameResolver;
use super::params::{self, NodeParams};
use super::pose::PoseCounters;
use super::security;
use super::sim_thread::{self, Command, Shared, Status};
use crate::Scene;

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

fn stamp_now() -> Time {
    let d = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .unwrap_or_default();
    Time {
        sec: d.as_secs() as i32,
        nanosec: d.subsec_nanos(),
    }
}

macro_rules! say {
    ($node:expr, $lvl:ident, $($arg:tt)+) => {{
        let text = format!($($arg)+);
        match LogLevel::$lvl {
            LogLevel::Error | LogLevel::Fatal => log::error!("{text}"),
            LogLevel::Warn => log::warn!("{text}"),
            LogLevel::Debug => log::debug!("{text}"),
            _ => log::info!("{text}"),
        }
        rosout!($node, LogLevel::$lvl, "{}", text);
    }};
}

mod endpoints;

use endpoints::Endpoints;
pub use endpoints::{cloud_qos, TfMessage};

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
                ("scene", ParameterValue::String(s)) => Some(s.clone()),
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

/// Most pose samples taken from one tool's subscription in one I/O pass
/// (the reader keeps at most its history depth; this bounds the pass even
/// if samples keep arriving while it runs).
const MAX_POSES_PER_PASS: usize = 1000;

fn v3(v: &nalgebra::Vector3<f64>) -> Vector3 {
    Vector3 {
        x: v.x,
        y: v.y,
        z: v.z,
    }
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
    if let Some(c) = engine.sim().calibration() {
        log::info!("{}", c.summary());
    }

    // ---- participant and context ----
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
    let (builder, sec_summary) = security::apply(builder, &sec_plan).map_err(|e| anyhow!(e))?;
    let participant = builder
        .build()
        .map_err(|e| anyhow!("DDS participant (security {sec_summary}): {e:?}"))?;
    log::info!("DDS security {sec_summary}");
    let context =
        Context::from_domain_participant(participant).map_err(|e| anyhow!("ROS context: {e:?}"))?;

    // ---- parameters ----
    // Every set goes through one ParamGate (all-or-nothing, atomic sets
    // too). Undeclared names are "allowed" only so that ros2-client hands
    // them to the gate, which refuses them with a reason.
    let gate = Arc::new(Mutex::new(params::ParamGate::new(params0.clone())));
    let current = Arc::new(Mutex::new(params0.clone()));
    let started = Arc::new(AtomicBool::new(false));
    let (cmd_tx, cmd_rx) = mpsc::channel::<Command>();
    let (log_tx, log_rx) = mpsc::channel::<String>();
    let mut options = NodeOptions::new()
        .enable_rosout(true)
        .start_parameter_services(true)
        .allow_undeclared_parameters(true);
    for (name, value) in params0.values() {
        options = options.declare_parameter(name, value);
    }
    {
        let gate = gate.clone();
        let started = started.clone();
        options = options.parameter_validator(Box::new(move |name, value| {
            if !started.load(Ordering::SeqCst) || name == "use_sim_time" {
                return Ok(());
            }
            gate.lock().unwrap().validate(name, value)
        }));
    }
    {
        let gate = gate.clone();
        let current = current.clone();
        let started = started.clone();
        let cmd_tx = Mutex::new(cmd_tx.clone());
        let log_tx = Mutex::new(log_tx);
        options = options.parameter_set_action(Box::new(move |name, value| {
            if !started.load(Ordering::SeqCst) || name == "use_sim_time" {
                return Ok(());
            }
            if let Some(next) = gate.lock().unwrap().apply(name, value)? {
                *current.lock().unwrap() = next.clone();
                let _ = cmd_tx.lock().unwrap().send(Command::Params(Box::new(next)));
            }
            let _ = log_tx
                .lock()
                .unwrap()
                .send(format!("parameter {name} set to {value:?}"));
            Ok(())
        }));
    }
    let node_name = NodeName::new(resolver.namespace(), resolver.node_name())
        .map_err(|e| anyhow!("node name: {e:?}"))?;
    let mut node = context
        .new_node(node_name, options)
        .map_err(|e| anyhow!("node: {e:?}"))?;

    // ---- endpoints ----
    let mut ep = Endpoints::new(&mut node, &resolver, &scene, params0.cloud_reliable)?;

    // ---- spinner (parameter services, discovery) ----
    let spinner = node.spinner().map_err(|e| anyhow!("spinner: {e:?}"))?;
    let spin_thread = std::thread::Builder::new()
        .name("ros_spinner".into())
        .spawn(move || {
            if let Err(e) = smol::block_on(spinner.spin()) {
                log::error!("spinner: {e:?}");
            }
        })?;
    started.store(true, Ordering::SeqCst);

    // ---- simulation thread ----
    let shared = Arc::new(Shared::default());
    let sim = sim_thread::spawn(
        scene.clone(),
        params0.clone(),
        engine,
        shared.clone(),
        cmd_rx,
    )?;
    let (lo, hi) = {
        let c = &scene.container;
        (c.lo(), c.hi())
    };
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

    // ---- I/O loop ----
    let mut next_pub = Instant::now();
    let mut next_diag = Instant::now() + Duration::from_secs(1);
    let mut next_status = Instant::now() + Duration::from_secs(1);
    let mut frame_requested = false;
    let t_start = Instant::now();
    let mut pose_counts = PoseCounters::default();
    let mut diag_prev = (0u64, 0u64, 0u64); // dropped, misses, quarantined at last diagnostics
    let mut last_error_logged: Option<String> = None;
    let mut warnings_logged = 0usize;
    while !stop.load(Ordering::SeqCst) {
        let p = current.lock().unwrap().clone();
        for line in log_rx.try_iter() {
            say!(node, Info, "{line}");
        }
        // reset requests
        loop {
            match ep.reset.receive_request() {
                Ok(Some((id, _))) => {
                    let _ = cmd_tx.send(Command::Reset);
                    say!(
                        node,
                        Warn,
                        "reset requested: restarting scene `{}`",
                        p.scene
                    );
                    let resp = TriggerResponse {
                        success: true,
                        message: format!("scene `{}` restarted", p.scene),
                    };
                    if let Err(e) = ep.reset.send_response(id, resp) {
                        log::warn!("reset response: {e:?}");
                    }
                }
                Ok(None) => break,
                Err(e) => {
                    log::warn!("reset request: {e:?}");
                    break;
                }
            }
        }
        // tool poses: every sample is checked and counted; only the newest
        // accepted one of this pass goes to the simulation (a flood is
        // coalesced, and the command queue holds at most one per tool per pass)
        let now_s = t_start.elapsed().as_secs_f64();
        for (k, t) in ep.tools.iter_mut().enumerate() {
            for _ in 0..MAX_POSES_PER_PASS {
                match t.pose_sub.take() {
                    Ok(Some((msg, _))) => {
                        match t
                            .intake
                            .offer(&msg, now_s, lo, hi, p.pose_margin, &mut pose_counts)
                        {
                            Ok(()) => {
                                if t.deadman.accepted(Instant::now()) {
                                    say!(node, Info, "tool {}: poses again, released", t.name);
                                }
                            }
                            Err(why) => {
                                log::debug!("tool {}: pose not used ({why:?})", t.name);
                            }
                        }
                    }
                    Ok(None) => break,
                    Err(e) => {
                        pose_counts.received += 1;
                        pose_counts.decode_errors += 1;
                        // rustdds consumes the sample that failed; go on
                        log::debug!("tool {}: undecodable pose sample: {e:?}", t.name);
                    }
                }
            }
            if let Some(iso) = t.intake.take(&mut pose_counts) {
                let _ = cmd_tx.send(Command::ToolTarget(k, iso));
            }
        }
        let dropped_poses_total = pose_counts.dropped() + pose_counts.decode_errors;
        for (k, t) in ep.tools.iter_mut().enumerate() {
            if t.deadman.expired(Instant::now(), p.pose_timeout) {
                let _ = cmd_tx.send(Command::HoldTool(k));
                say!(
                    node,
                    Warn,
                    "tool {}: no pose for {} s (pose_timeout), holding still",
                    t.name,
                    p.pose_timeout
                );
            }
        }
        let st: Status = shared.status.lock().unwrap().clone();
        for w in st.warnings.iter().skip(warnings_logged) {
            say!(node, Warn, "{w}");
        }
        warnings_logged = st.warnings.len();
        if st.last_error != last_error_logged {
            if let Some(e) = &st.last_error {
                say!(node, Error, "{e}");
            }
            last_error_logged = st.last_error.clone();
        }
        let now = Instant::now();
        // cloud + scalars at publish_rate
        if now >= next_pub && !frame_requested {
            shared.want_frame.store(true, Ordering::SeqCst);
            frame_requested = true;
        }
        if frame_requested {
            if let Some(frame) = shared.frame.lock().unwrap().take() {
                frame_requested = false;
                next_pub += Duration::from_secs_f64(1.0 / p.publish_rate);
                if next_pub < now {
                    next_pub = now;
                }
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
                if let Err(e) = ep.cloud.publish(cloud) {
                    log::debug!("cloud frame dropped: {e:?}");
                }
                let r = &st.report;
                let _ = ep.count.publish(UInt32 {
                    data: r.step.particles as u32,
                });
                let _ = ep.h.publish(Float64 { data: r.step.h });
                let _ = ep.beta.publish(Float64 {
                    data: r.step.stiffness,
                });
                let _ = ep.ke.publish(Float64 {
                    data: r.step.kinetic_energy,
                });
                let _ = ep.state.publish(FluidState {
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
                });
                let mut tfs = Vec::new();
                for (t, ts) in ep.tools.iter().zip(st.tools.iter()) {
                    // wrench in the tool frame, torque about the tool origin
                    let inv = ts.pose.rotation.inverse();
                    let _ = t.wrench_pub.publish(WrenchStamped {
                        header: Header {
                            stamp: header.stamp.clone(),
                            frame_id: t.frame.clone(),
                        },
                        wrench: Wrench {
                            force: v3(&(inv * ts.wrench.force)),
                            torque: v3(&(inv * ts.wrench.torque)),
                        },
                    });
                    let q = ts.pose.rotation.quaternion();
                    tfs.push(TransformStamped {
                        header: header.clone(),
                        child_frame_id: t.frame.clone(),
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
                    let _ = ep.tf.publish(TfMessage { transforms: tfs });
                }
            }
        }
        // diagnostics at 1 Hz
        if now >= next_diag {
            next_diag += Duration::from_secs(1);
            let health = Health {
                real_time_factor: st.real_time_factor,
                deadline_misses: st.deadline_misses - diag_prev.1,
                dropped_poses: dropped_poses_total - diag_prev.0,
                quarantined: st.quarantined_total - diag_prev.2,
                step_error: st.step_error.clone(),
                tools_held: ep
                    .tools
                    .iter()
                    .filter(|t| t.deadman.held())
                    .map(|t| t.name.clone())
                    .collect(),
            };
            diag_prev = (
                dropped_poses_total,
                st.deadline_misses,
                st.quarantined_total,
            );
            let (level, message) = diag::assess(&health);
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
                hardware_id: fqn.clone(),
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
                    kv("dropped_poses_total", dropped_poses_total.to_string()),
                    kv("pose_timeout_s", format!("{}", p.pose_timeout)),
                    kv("tools_held", health.tools_held.join(",")),
                ],
            };
            status.values.extend(
                pose_counts
                    .key_values()
                    .into_iter()
                    .map(|(k, v)| kv(k, v.to_string())),
            );
            status.values.extend([
                kv(
                    "parameter_sets_rejected_total",
                    gate.lock().unwrap().rejected.to_string(),
                ),
                kv("quarantined_last_s", health.quarantined.to_string()),
                kv("quarantined_total", st.quarantined_total.to_string()),
                kv("resets", st.resets.to_string()),
            ]);
            let _ = ep.diag.publish(DiagnosticArray {
                header: Header {
                    stamp: stamp_now(),
                    frame_id: String::new(),
                },
                status: vec![status],
            });
        }
        if cfg.status_line && now >= next_status {
            next_status += Duration::from_secs(1);
            let r = &st.report;
            println!(
                "[{fqn}] t={:.2}s n={} target={} s={:.2} rtf={:.2} h={:.4}m beta={:.0}Pa KE={:.3e}J step={:.2}ms misses={} dropped_poses={}",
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
        std::thread::sleep(Duration::from_millis(3));
    }

    // ---- shutdown: sim thread, endpoints, node (stops the spinner), context ----
    let t0 = Instant::now();
    say!(node, Info, "{fqn} shutting down");
    shared.stop.store(true, Ordering::SeqCst);
    let _ = sim.join();
    ep.close();
    drop(node);
    let _ = spin_thread.join();
    drop(context);
    log::info!(
        "shutdown complete in {:.0} ms",
        t0.elapsed().as_secs_f64() * 1e3
    );
    Ok(())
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
