//! In-process DDS tests of the node: a ros2-client peer on loopback.
//! Ignored by default (they need DDS); scripts/ros_tests.sh runs them inside
//! a private network namespace:
//!   cargo test --release --test ros_node -- --ignored --test-threads=1

use std::net::Ipv4Addr;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

use adaptive_sph::ros::args::{parse_args, DiscoveryRange};
use adaptive_sph::ros::cloud::read_field;
use adaptive_sph::ros::msgs::{FluidState, PointCloud2Fast, FLUID_STATE_TYPE};
use adaptive_sph::ros::NodeConfig;
use adaptive_sph::Scene;
use ros2_client::parameters::raw;
use ros2_client::qos::{Durability, History, Reliability, WhenFull};
use ros2_client::rcl_interfaces::{
    GetParametersRequest, GetParametersResponse, SetParametersRequest, SetParametersResponse,
};
use ros2_client::{
    Client, Context, Message, MessageTypeName, Name, Node, NodeName, NodeOptions, QosProfile,
    ServiceMapping, ServiceTypeName,
};
use ros2_interfaces_jazzy_serde::builtin_interfaces::msg::Time;
use ros2_interfaces_jazzy_serde::diagnostic_msgs::msg::DiagnosticArray;
use ros2_interfaces_jazzy_serde::geometry_msgs::msg::{
    Point, Pose, PoseStamped, Quaternion, WrenchStamped,
};
use ros2_interfaces_jazzy_serde::std_msgs::msg::{Header, UInt32};
use rustdds::DomainParticipantBuilder;

/// A small tank (10 x 10 x 5 = 500 particles) with a sphere tool above the fluid.
fn scene_file() -> String {
    let body = |shape: &str| {
        format!(
            "name: ros_test\ncontainer: {{min: [0.0, 0.0, 0.0], max: [0.6, 0.3, 0.4]}}\n\
             fluid:\n  spacing: 0.03\n  blocks:\n    - {{min: [0.0, 0.0, 0.0], max: [0.3, 0.3, 0.15]}}\n\
             solver: {{dt: 0.001, viscosity: 0.05}}\n\
             tools:\n  - name: stylus\n    shape: {shape}\n    position: [0.45, 0.15, 0.3]\nseed: 1\n"
        )
    };
    // the core's YAML form of the tool shape (it has changed; accept each)
    let text = [
        body("{type: sphere, radius: 0.05}"),
        body("!sphere {radius: 0.05}"),
        body("{sphere: {radius: 0.05}}"),
    ]
    .into_iter()
    .find(|t| Scene::from_yaml(t, "ros_test").is_ok())
    .expect("test scene parses");
    let path = std::path::Path::new(env!("CARGO_TARGET_TMPDIR"))
        .join(format!("adaptive_sph_ros_test_{}.yaml", std::process::id()));
    std::fs::write(&path, text).unwrap();
    path.to_string_lossy().into_owned()
}

struct Running {
    stop: Arc<AtomicBool>,
    handle: Option<JoinHandle<anyhow::Result<()>>>,
}

impl Drop for Running {
    fn drop(&mut self) {
        self.stop.store(true, Ordering::SeqCst);
        if let Some(h) = self.handle.take() {
            let t = Instant::now();
            h.join().unwrap().unwrap();
            assert!(
                t.elapsed() < Duration::from_secs(1),
                "shutdown took {:?}",
                t.elapsed()
            );
        }
    }
}

fn start_node(domain: u16, extra: &[&str]) -> Running {
    std::env::set_var("ROS_DISTRO", "jazzy");
    let scene = scene_file();
    let mut argv = vec!["--scene", scene.as_str(), "--ros-args"];
    argv.extend_from_slice(extra);
    let cfg = NodeConfig {
        cli: parse_args(&argv).unwrap(),
        domain_id: domain,
        discovery: DiscoveryRange::Localhost,
        status_line: false,
    };
    let stop = Arc::new(AtomicBool::new(false));
    let s = stop.clone();
    let handle = std::thread::spawn(move || adaptive_sph::ros::run(cfg, s));
    Running {
        stop,
        handle: Some(handle),
    }
}

struct Peer {
    node: Node,
    _context: Context,
}

fn peer(domain: u16) -> Peer {
    let dp = DomainParticipantBuilder::new(domain)
        .with_only_networks([Ipv4Addr::LOCALHOST])
        .build()
        .unwrap();
    let context = Context::from_domain_participant(dp).unwrap();
    let node = context
        .new_node(
            NodeName::new("/", "ros_node_test_peer").unwrap(),
            NodeOptions::new().enable_rosout(false),
        )
        .unwrap();
    Peer {
        node,
        _context: context,
    }
}

fn reliable() -> QosProfile {
    QosProfile::publisher_default()
        .reliability(Reliability::Reliable {
            when_full: WhenFull::DEFAULT,
        })
        .durability(Durability::Volatile)
        .history(History::KeepLast { depth: 10 })
}

fn best_effort() -> QosProfile {
    QosProfile::subscription_default()
        .reliability(Reliability::BestEffort)
        .durability(Durability::Volatile)
        .history(History::KeepLast { depth: 1 })
}

fn wait_for<T>(timeout: Duration, mut f: impl FnMut() -> Option<T>) -> Option<T> {
    let end = Instant::now() + timeout;
    while Instant::now() < end {
        if let Some(v) = f() {
            return Some(v);
        }
        std::thread::sleep(Duration::from_millis(5));
    }
    None
}

fn cloud_sub(p: &mut Peer) -> ros2_client::Subscription<PointCloud2Fast> {
    let qos = best_effort();
    let t = p
        .node
        .create_topic(
            &Name::new("/adaptive_sph", "particles").unwrap(),
            MessageTypeName::new("sensor_msgs", "PointCloud2"),
            &qos,
        )
        .unwrap();
    p.node
        .create_subscription::<PointCloud2Fast>(&t, Some(qos))
        .unwrap()
}

fn latest<M: Message + 'static>(s: &ros2_client::Subscription<M>, timeout: Duration) -> Option<M> {
    wait_for(timeout, || {
        let mut last = None;
        while let Ok(Some((m, _))) = s.take() {
            last = Some(m);
        }
        last
    })
}

fn call<Req: Message + Clone + 'static, Resp: Message + 'static>(
    c: &Client<Req, Resp>,
    req: Req,
) -> Resp {
    let end = Instant::now() + Duration::from_secs(20);
    while Instant::now() < end {
        if let Ok(id) = c.send_request(req.clone()) {
            let got = wait_for(Duration::from_millis(700), || match c.receive_response() {
                Ok(Some((rid, r))) if rid == id => Some(r),
                _ => None,
            });
            if let Some(r) = got {
                return r;
            }
        }
    }
    panic!("no service reply");
}

fn pv_double(x: f64) -> raw::ParameterValue {
    ros2_client::ParameterValue::Double(x).into()
}

#[test]
#[ignore = "DDS: run by scripts/ros_tests.sh inside unshare -n"]
fn cloud_layout_and_values() {
    let _node = start_node(
        41,
        &[
            "-p",
            "cloud_fields:=[speed, density]",
            "-p",
            "frame_id:=lab",
        ],
    );
    let mut p = peer(41);
    let sub = cloud_sub(&mut p);
    let c = latest(&sub, Duration::from_secs(20)).expect("a cloud");
    assert_eq!(c.header.frame_id, "lab");
    assert_eq!((c.height, c.width), (1, 500));
    let names: Vec<&str> = c.fields.iter().map(|f| f.name.as_str()).collect();
    assert_eq!(names, ["x", "y", "z", "speed", "density"]);
    assert!(c
        .fields
        .iter()
        .enumerate()
        .all(|(i, f)| f.offset == 4 * i as u32 && f.datatype == 7 && f.count == 1));
    assert_eq!(c.point_step, 20);
    assert_eq!(c.row_step as usize, c.data.len());
    assert!(!c.is_bigendian);
    for i in 0..c.width as usize {
        let (x, y, z) = (
            read_field(&c, i, "x").unwrap(),
            read_field(&c, i, "y").unwrap(),
            read_field(&c, i, "z").unwrap(),
        );
        assert!(
            (-0.01..=0.61).contains(&x)
                && (-0.01..=0.31).contains(&y)
                && (-0.01..=0.41).contains(&z),
            "point {i}: {x} {y} {z}"
        );
        let rho = read_field(&c, i, "density").unwrap();
        assert!(rho > 500.0 && rho < 1500.0, "density {rho}");
        assert!(read_field(&c, i, "speed").unwrap() >= 0.0);
    }
    // a second frame arrives too (periodic publishing)
    assert!(latest(&sub, Duration::from_secs(5)).is_some());
}

#[test]
#[ignore = "DDS: run by scripts/ros_tests.sh inside unshare -n"]
fn parameters_get_set_and_reject() {
    let _node = start_node(42, &[]);
    let mut p = peer(42);
    let (get, set) = param_clients(&mut p);
    let get_vals = |names: &[&str]| -> Vec<ros2_client::ParameterValue> {
        let r = call(
            &get,
            GetParametersRequest {
                names: names.iter().map(|s| s.to_string()).collect(),
            },
        );
        r.values.into_iter().map(Into::into).collect()
    };
    use ros2_client::ParameterValue as V;
    let v = get_vals(&[
        "transition_time",
        "mass_compensation",
        "dt",
        "frame_id",
        "nope",
    ]);
    assert_eq!(v[0], V::Double(2.0));
    assert_eq!(v[1], V::String("paper_viscous".into()));
    assert_eq!(v[2], V::Double(0.001));
    assert_eq!(v[3], V::String("world".into()));
    assert_eq!(v[4], V::NotSet);

    let r = call(
        &set,
        SetParametersRequest {
            parameter: vec![
                raw::Parameter {
                    name: "transition_time".into(),
                    value: pv_double(0.5),
                },
                raw::Parameter {
                    name: "stiffness".into(),
                    value: pv_double(-1.0),
                },
                raw::Parameter {
                    name: "h_factor".into(),
                    value: pv_double(3.0),
                },
                raw::Parameter {
                    name: "dt".into(),
                    value: V::Integer(1).into(),
                },
                raw::Parameter {
                    name: "mass_compensation".into(),
                    value: V::String("kernel".into()).into(),
                },
            ],
        },
    );
    let res: Vec<(bool, String)> = r
        .results
        .iter()
        .map(|x| (x.successful, x.reason.clone()))
        .collect();
    assert!(res[0].0, "{res:?}");
    assert!(!res[1].0 && res[1].1.contains("stiffness"), "{res:?}");
    assert!(!res[2].0 && res[2].1.contains("read-only"), "{res:?}");
    assert!(!res[3].0, "{res:?}");
    assert!(res[4].0, "{res:?}");
    let v = get_vals(&[
        "transition_time",
        "stiffness",
        "h_factor",
        "mass_compensation",
    ]);
    assert_eq!(v[0], V::Double(0.5));
    assert_eq!(v[1], V::Double(50_000.0), "old value kept");
    assert_eq!(v[2], V::Double(2.0));
    assert_eq!(v[3], V::String("kernel".into()));
}

#[test]
#[ignore = "DDS: run by scripts/ros_tests.sh inside unshare -n"]
fn tool_pose_displaces_fluid_and_wrench_opposes_motion() {
    let _node = start_node(43, &[]);
    let mut p = peer(43);
    let sub = cloud_sub(&mut p);
    let rq = reliable();
    let wt = p
        .node
        .create_topic(
            &Name::new("/adaptive_sph/tools/stylus", "wrench").unwrap(),
            MessageTypeName::new("geometry_msgs", "WrenchStamped"),
            &rq,
        )
        .unwrap();
    let wrench_sub = p
        .node
        .create_subscription::<WrenchStamped>(&wt, Some(rq.clone()))
        .unwrap();
    let pt = p
        .node
        .create_topic(
            &Name::new("/adaptive_sph/tools/stylus", "pose").unwrap(),
            MessageTypeName::new("geometry_msgs", "PoseStamped"),
            &rq,
        )
        .unwrap();
    let pose_pub = p
        .node
        .create_publisher::<PoseStamped>(&pt, Some(rq))
        .unwrap();

    let start = nalgebra::Vector3::new(0.45, 0.15, 0.3);
    let target = nalgebra::Vector3::new(0.15, 0.15, 0.07);
    let dir = (target - start).normalize();
    let near = |c: &PointCloud2Fast, r: f32| {
        (0..c.width as usize)
            .filter(|&i| {
                let d = [
                    read_field(c, i, "x").unwrap() - target.x as f32,
                    read_field(c, i, "y").unwrap() - target.y as f32,
                    read_field(c, i, "z").unwrap() - target.z as f32,
                ];
                (d[0] * d[0] + d[1] * d[1] + d[2] * d[2]).sqrt() < r
            })
            .count()
    };
    let before = latest(&sub, Duration::from_secs(20)).expect("a cloud");
    let n_before = near(&before, 0.04);
    assert!(n_before > 5, "fluid at the target before: {n_before}");

    let mut opposing = None;
    let mut seq = 1;
    let end = Instant::now() + Duration::from_secs(12);
    let mut after = 0usize;
    while Instant::now() < end {
        pose_pub
            .publish(PoseStamped {
                header: Header {
                    stamp: Time {
                        sec: 10,
                        nanosec: seq,
                    },
                    frame_id: "world".into(),
                },
                pose: Pose {
                    position: Point {
                        x: target.x,
                        y: target.y,
                        z: target.z,
                    },
                    orientation: Quaternion {
                        x: 0.0,
                        y: 0.0,
                        z: 0.0,
                        w: 1.0,
                    },
                },
            })
            .unwrap();
        seq += 1;
        while let Ok(Some((w, _))) = wrench_sub.take() {
            assert_eq!(w.header.frame_id, "adaptive_sph_stylus");
            let f = nalgebra::Vector3::new(w.wrench.force.x, w.wrench.force.y, w.wrench.force.z);
            if f.norm() > 1e-3 && f.dot(&dir) < 0.0 && opposing.is_none() {
                opposing = Some(f);
            }
        }
        if let Some(c) = latest(&sub, Duration::from_millis(200)) {
            after = near(&c, 0.04);
            if after == 0 && opposing.is_some() {
                break;
            }
        }
    }
    let f = opposing.expect("a non-zero wrench opposing the motion");
    assert!(
        after == 0,
        "particles left near the tool centre: {after} (before {n_before})"
    );
    eprintln!("wrench opposing motion: {f:?}; particles near target {n_before} -> {after}");
}

type GetClient = Client<GetParametersRequest, GetParametersResponse>;
type SetClient = Client<SetParametersRequest, SetParametersResponse>;

fn param_clients(p: &mut Peer) -> (GetClient, SetClient) {
    let q = QosProfile::publisher_default()
        .reliability(Reliability::Reliable {
            when_full: WhenFull::DEFAULT,
        })
        .history(History::KeepLast { depth: 1 });
    let get = p
        .node
        .create_client::<GetParametersRequest, GetParametersResponse>(
            ServiceMapping::Enhanced,
            &Name::new("/adaptive_sph", "get_parameters").unwrap(),
            &ServiceTypeName::new("rcl_interfaces", "GetParameters"),
            q.clone(),
            q.clone(),
        )
        .unwrap();
    let set = p
        .node
        .create_client::<SetParametersRequest, SetParametersResponse>(
            ServiceMapping::Enhanced,
            &Name::new("/adaptive_sph", "set_parameters").unwrap(),
            &ServiceTypeName::new("rcl_interfaces", "SetParameters"),
            q.clone(),
            q,
        )
        .unwrap();
    (get, set)
}

fn get_params(get: &GetClient, names: &[&str]) -> Vec<ros2_client::ParameterValue> {
    let r = call(
        get,
        GetParametersRequest {
            names: names.iter().map(|s| s.to_string()).collect(),
        },
    );
    r.values.into_iter().map(Into::into).collect()
}

fn set_params(set: &SetClient, ps: &[(&str, ros2_client::ParameterValue)]) -> Vec<(bool, String)> {
    let r = call(
        set,
        SetParametersRequest {
            parameter: ps
                .iter()
                .map(|(n, v)| raw::Parameter {
                    name: n.to_string(),
                    value: v.clone().into(),
                })
                .collect(),
        },
    );
    r.results
        .iter()
        .map(|x| (x.successful, x.reason.clone()))
        .collect()
}

fn reliable_sub<M: Message + 'static>(
    p: &mut Peer,
    (dir, base): (&str, &str),
    (pkg, ty): (&str, &str),
) -> ros2_client::Subscription<M> {
    let qos = reliable();
    let t = p
        .node
        .create_topic(
            &Name::new(dir, base).unwrap(),
            MessageTypeName::new(pkg, ty),
            &qos,
        )
        .unwrap();
    p.node.create_subscription::<M>(&t, Some(qos)).unwrap()
}

/// `transition_time`, `mass_compensation` and `ramp` set through the
/// parameter service take effect in the running simulation: with adaptive
/// off, a lower `target_particles` starts a transition of exactly T_b
/// (simulated time) after which ~/particle_count is exactly the target; the
/// simulation reports the mode it uses on /diagnostics. A bad mode string is
/// rejected with a reason and the old value kept.
#[test]
#[ignore = "DDS: run by scripts/ros_tests.sh inside unshare -n"]
fn transition_time_and_mass_compensation_applied_live() {
    use ros2_client::ParameterValue as V;
    const TB: f64 = 0.5;
    let _node = start_node(44, &[]);
    let mut p = peer(44);
    let (get, set) = param_clients(&mut p);
    let count_sub: ros2_client::Subscription<UInt32> = reliable_sub(
        &mut p,
        ("/adaptive_sph", "particle_count"),
        ("std_msgs", "UInt32"),
    );
    let state_sub: ros2_client::Subscription<FluidState> =
        reliable_sub(&mut p, ("/adaptive_sph", "state"), FLUID_STATE_TYPE);
    let diag_sub: ros2_client::Subscription<DiagnosticArray> = reliable_sub(
        &mut p,
        ("/", "diagnostics"),
        ("diagnostic_msgs", "DiagnosticArray"),
    );
    let s0 = latest(&state_sub, Duration::from_secs(20)).expect("a state");
    assert_eq!((s0.count, s0.target_count), (500, 500), "{s0:?}");
    assert_eq!(s0.transition_progress, 1.0);

    // a bad mode: rejected with the reason, old value kept
    let res = set_params(&set, &[("mass_compensation", V::String("magic".into()))]);
    assert!(
        !res[0].0 && res[0].1.contains("mass_compensation") && res[0].1.contains("paper_viscous"),
        "{res:?}"
    );
    assert_eq!(
        get_params(&get, &["mass_compensation"]),
        [V::String("paper_viscous".into())]
    );

    let res = set_params(
        &set,
        &[
            ("adaptive", V::Boolean(false)),
            ("transition_time", V::Double(TB)),
            ("mass_compensation", V::String("kernel".into())),
            ("ramp", V::String("linear".into())),
            ("target_particles", V::Integer(400)),
        ],
    );
    assert!(res.iter().all(|r| r.0), "{res:?}");
    assert_eq!(
        get_params(&get, &["transition_time", "mass_compensation", "ramp"]),
        [
            V::Double(TB),
            V::String("kernel".into()),
            V::String("linear".into())
        ]
    );

    // follow the transition on ~/state and ~/particle_count
    let mut during: Vec<(f64, f64, u32)> = Vec::new(); // (sim time, progress, count)
    let mut done_at = None;
    let mut counts: Vec<u32> = Vec::new();
    let end = Instant::now() + Duration::from_secs(15);
    while Instant::now() < end && done_at.is_none() {
        while let Ok(Some((s, _))) = state_sub.take() {
            if s.target_count == 400 && s.transition_progress < 1.0 {
                during.push((s.sim_time, s.transition_progress, s.count));
            }
            if s.count == 400 && done_at.is_none() {
                assert_eq!(s.transition_progress, 1.0, "{s:?}");
                done_at = Some(s.sim_time);
            }
        }
        while let Ok(Some((c, _))) = count_sub.take() {
            counts.push(c.data);
        }
        std::thread::sleep(Duration::from_millis(10));
    }
    let done_at = done_at.expect("the count reached the target");
    assert!(during.len() >= 3, "transition samples: {during:?}");
    assert!(during.iter().all(|d| d.2 == 500), "{during:?}");
    let (a, b) = (during[0], during[during.len() - 1]);
    let tb = (b.0 - a.0) / (b.1 - a.1);
    assert!((tb / TB - 1.0).abs() < 0.05, "T_b measured {tb} s");
    let t0 = a.0 - a.1 * TB;
    let took = done_at - t0;
    assert!(
        (TB - 1e-6..TB + 0.25).contains(&took),
        "count reached 400 after {took} s of simulated time"
    );
    // ~/particle_count: 500 until the end of the transition, then exactly 400
    let c = latest(&count_sub, Duration::from_secs(5)).expect("a count");
    counts.push(c.data);
    let first_400 = counts.iter().position(|&c| c == 400).expect("count 400");
    assert!(
        counts[..first_400].iter().all(|&c| c == 500)
            && counts[first_400..].iter().all(|&c| c == 400),
        "{counts:?}"
    );
    std::thread::sleep(Duration::from_millis(300));
    assert_eq!(
        latest(&count_sub, Duration::from_secs(5)).unwrap().data,
        400
    );

    // the simulation reports the parameters it runs with
    let kv = wait_for(Duration::from_secs(5), || {
        let mut got = None;
        while let Ok(Some((d, _))) = diag_sub.take() {
            if let Some(st) = d.status.first() {
                got = Some(st.values.clone());
            }
        }
        got
    })
    .expect("diagnostics");
    let val = |k: &str| {
        kv.iter()
            .find(|x| x.key == k)
            .map(|x| x.value.clone())
            .unwrap_or_default()
    };
    assert_eq!(val("mass_compensation"), "kernel", "{kv:?}");
    assert_eq!(val("transition_time_s"), "0.5", "{kv:?}");
    assert_eq!(val("ramp"), "linear", "{kv:?}");
    assert_eq!(val("adaptive"), "false", "{kv:?}");
    assert_eq!(val("particles"), "400", "{kv:?}");
    eprintln!(
        "transition: {} samples, T_b measured {tb:.4} s, count 400 at {took:.3} s after the start",
        during.len()
    );
}
