//! DDS Security of the node (cargo feature `security`): in-process rustdds /
//! ros2-client peers on loopback, with and without credentials. Ignored by
//! default (they need DDS); scripts/ros_tests.sh runs them inside a private
//! network namespace:
//!   cargo test --release --test ros_security -- --ignored --test-threads=1
//!
//! The keystore is made by scripts/make_keystore.sh (openssl) in a temporary
//! directory: the node's enclave `/adaptive_sph`, a client `/teleop` allowed
//! everything, a client `/viewer` allowed only the state topics, and a second
//! keystore with its own CA whose `/teleop` the node must not trust. The
//! governance requires authentication and encrypts discovery, liveliness and
//! every topic's submessages (the payload inside them).
#![cfg(feature = "security")]

mod common;

use std::path::{Path, PathBuf};
use std::process::Command;
use std::sync::OnceLock;
use std::time::{Duration, Instant};

use adaptive_sph::ros::node::{run_with_security, TfMessage};
use adaptive_sph::ros::security::{enclave_dir, secure_builder, Security, Strategy};
use common::{
    latest, loopback, node_config, peer_on, pose, reliable, set_request, tf_sub, try_call,
    try_cloud_sub, try_get_client, try_pose_pub, try_service_client, try_set_client, try_subscribe,
    wait_for, GetClient, Peer, Running, Sub, TOOL_START, UNIT,
};
use ros2_client::rcl_interfaces::GetParametersRequest;
use ros2_client::{Client, ParameterValue, ServiceMapping};
use ros2_interfaces_jazzy_serde::geometry_msgs::msg::PoseStamped;
use ros2_interfaces_jazzy_serde::std_msgs::msg::UInt32;
use ros2_interfaces_jazzy_serde::std_srvs::srv::{TriggerRequest, TriggerResponse};

/// The keystores, made once per test process.
struct Keystores {
    ours: PathBuf,
    other: PathBuf,
}

fn keystores() -> &'static Keystores {
    static K: OnceLock<Keystores> = OnceLock::new();
    K.get_or_init(|| {
        let root = std::path::Path::new(env!("CARGO_TARGET_TMPDIR"))
            .join(format!("sph_sec_test_{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&root);
        let script = concat!(env!("CARGO_MANIFEST_DIR"), "/scripts/make_keystore.sh");
        let make = |dir: &Path, args: &[&str]| {
            let out = Command::new("bash")
                .arg(script)
                .arg(dir)
                .args(args)
                .output()
                .expect("run make_keystore.sh");
            assert!(
                out.status.success(),
                "make_keystore.sh failed: {}",
                String::from_utf8_lossy(&out.stderr)
            );
        };
        let ours = root.join("ours");
        make(
            &ours,
            &[
                "--domain", "60-74", "--client", "/teleop", "--client", "/viewer", "--allow",
                "state",
            ],
        );
        let other = root.join("other");
        make(&other, &["--domain", "60-74", "--client", "/teleop"]);
        Keystores { ours, other }
    })
}

/// The test tank of tests/common (500 particles, one sphere tool).
fn scene_file() -> String {
    common::write_scene("sph_sec_scene", &common::tank_yaml("ros_test", "", ""))
}

/// The node with security enforced, enclave `/adaptive_sph` of our keystore.
fn spawn_secure_node(domain: u16) -> Running {
    let scene = scene_file();
    let cfg = node_config(domain, &["--scene", scene.as_str()]);
    let sec = Security::On {
        strategy: Strategy::Enforce,
        keystore: Some(keystores().ours.clone()),
        enclave: "/adaptive_sph".into(),
    };
    Running::spawn(move |stop| run_with_security(cfg, &sec, stop))
}

/// Starts the secure node on `domain` and waits until an authorised client
/// receives its cloud; returns the node and the domain it runs on.
/// rustdds 0.15.1 can deadlock a secure participant that creates topics
/// while its discovery thread handles a peer (seen once, a CI dry run of
/// 2026-12-24: the node's thread in `create_topic` waiting for the security
/// plugins' lock, the discovery thread for the participant's, and the test
/// then waiting forever to join it). A node that has not published within
/// 20 s is left running, never joined, and started again on another domain
/// 5 up (the keystores grant 60–74; the binary's test uses 64), at most
/// three times.
fn start_secure_node(domain: u16) -> (Running, u16) {
    for attempt in 0..3 {
        let d = domain + 5 * attempt;
        let node = spawn_secure_node(d);
        let mut p = peer(d, ours("/teleop"), "teleop_ready");
        let ready = try_cloud_sub(&mut p)
            .ok()
            .and_then(|c| latest(&c, Duration::from_secs(20)))
            .is_some();
        drop(p);
        if ready {
            return (node, d);
        }
        eprintln!("the secure node on domain {d} published nothing in 20 s: started again");
        node.leak();
    }
    panic!("the secure node published nothing on three domains");
}

/// A loopback peer; secured with the enclave directory `enclave` if given.
fn peer(domain: u16, enclave: Option<PathBuf>, name: &str) -> Peer {
    let mut b = loopback(domain);
    if let Some(dir) = &enclave {
        b = secure_builder(b, dir);
    }
    peer_on(b, name)
}

fn ours(enclave: &str) -> Option<PathBuf> {
    Some(enclave_dir(&keystores().ours, enclave))
}

fn get_param(c: &GetClient, name: &str) -> ParameterValue {
    let r = try_call(
        c,
        GetParametersRequest {
            names: vec![name.into()],
        },
        Duration::from_secs(20),
    )
    .expect("get_parameters reply to an authorised client");
    r.values[0].clone().into()
}

/// A pose of the stylus stamped now.
fn pose_at(p: [f64; 3]) -> PoseStamped {
    let d = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .unwrap();
    pose(
        p[0],
        p[1],
        p[2],
        UNIT,
        (d.as_secs() as i32, d.subsec_nanos()),
    )
}

/// The tool's translation on /tf, as an authorised client sees it.
fn tool_position(tf: &Sub<TfMessage>) -> [f64; 3] {
    let m = latest(tf, Duration::from_secs(20)).expect("an authorised client receives /tf");
    let t = &m.transforms[0].transform.translation;
    [t.x, t.y, t.z]
}

/// The intruder's attempts: subscribe the cloud, call set_parameters and
/// publish a tool pose for `span`. Returns (clouds received, replies
/// received); endpoints it may not create locally are skipped.
fn intrude(p: &mut Peer, span: Duration) -> (usize, usize) {
    let cloud = try_cloud_sub(p).ok();
    let set = try_set_client(p).ok();
    let pose = try_pose_pub(p, reliable(10)).ok();
    let (mut clouds, mut replies) = (0, 0);
    let end = Instant::now() + span;
    while Instant::now() < end {
        if let Some(s) = &cloud {
            while let Ok(Some(_)) = s.take() {
                clouds += 1;
            }
        }
        if let Some(c) = &set {
            let _ = c.send_request(set_request(&[(
                "pose_margin",
                ParameterValue::Double(0.123),
            )]));
            while let Ok(Some(_)) = c.receive_response() {
                replies += 1;
            }
        }
        if let Some(w) = &pose {
            let _ = w.publish(pose_at([0.15, 0.15, 0.1]));
        }
        std::thread::sleep(Duration::from_millis(50));
    }
    (clouds, replies)
}

/// The node's default of `pose_margin`, which the intruders try to change.
const POSE_MARGIN: f64 = 0.5;

/// How long an intruder tries: several discovery and handshake rounds (an
/// authorised client gets its first cloud within ~1-2 s here).
const INTRUSION: Duration = Duration::from_secs(6);

#[test]
#[ignore = "DDS: run by scripts/ros_tests.sh inside unshare -n"]
fn authorised_client_receives_cloud_sets_parameter_and_moves_tool() {
    let (_node, d) = start_secure_node(60);
    let mut p = peer(d, ours("/teleop"), "teleop");
    let cloud = try_cloud_sub(&mut p).unwrap();
    let c = latest(&cloud, Duration::from_secs(30)).expect("encrypted cloud received");
    assert_eq!(c.width, 500);
    assert_eq!(c.data.len(), 500 * c.point_step as usize);
    let get = try_get_client(&mut p).unwrap();
    let set = try_set_client(&mut p).unwrap();
    assert_eq!(
        get_param(&get, "pose_margin"),
        ParameterValue::Double(POSE_MARGIN)
    );
    let r = try_call(
        &set,
        set_request(&[("pose_margin", ParameterValue::Double(0.25))]),
        Duration::from_secs(20),
    )
    .expect("set_parameters reply");
    assert!(r.results[0].successful, "{:?}", r.results[0].reason);
    assert_eq!(get_param(&get, "pose_margin"), ParameterValue::Double(0.25));
    // the Cyclone form (rmw_cyclonedds' cdds_request_header_t before the
    // payload, ros2-client's Cyclone mapping) is answered by the secure node
    // too, on the same rq/rr topics the permissions grant (from a participant
    // of its own, as an rmw_cyclonedds process would be)
    let mut pc = peer(d, ours("/teleop"), "teleop_cyclone");
    let cget: GetClient = try_service_client(
        &mut pc,
        ServiceMapping::Cyclone,
        "get_parameters",
        ("rcl_interfaces", "GetParameters"),
    )
    .unwrap();
    let r = try_call(
        &cget,
        GetParametersRequest {
            names: vec!["pose_margin".into()],
        },
        Duration::from_secs(20),
    )
    .expect("get_parameters reply in the Cyclone form");
    assert_eq!(
        ParameterValue::from(r.values[0].clone()),
        ParameterValue::Double(0.25)
    );
    let reset: Client<TriggerRequest, TriggerResponse> = try_service_client(
        &mut pc,
        ServiceMapping::Cyclone,
        "reset",
        ("std_srvs", "Trigger"),
    )
    .unwrap();
    let r = try_call(&reset, TriggerRequest {}, Duration::from_secs(20))
        .expect("reset reply in the Cyclone form");
    assert!(r.success, "{r:?}");
    // the tool follows this client's poses
    let tf = tf_sub(&mut p, reliable(100));
    let w = try_pose_pub(&mut p, reliable(10)).unwrap();
    let target = [0.3, 0.15, 0.3];
    let moved = wait_for(Duration::from_secs(20), || {
        let _ = w.publish(pose_at(target));
        let x = tool_position(&tf);
        // 1 mm: the tool is driven to the commanded pose at up to 5 m/s
        ((x[0] - target[0]).abs() < 1e-3).then_some(x)
    });
    assert!(moved.is_some(), "tool did not move to the authorised pose");
}

#[test]
#[ignore = "DDS: run by scripts/ros_tests.sh inside unshare -n"]
fn participant_without_credentials_gets_nothing_and_changes_nothing() {
    let (_node, d) = start_secure_node(61);
    let mut good = peer(d, ours("/teleop"), "teleop");
    let good_cloud = try_cloud_sub(&mut good).unwrap();
    let tf = tf_sub(&mut good, reliable(100));
    let get = try_get_client(&mut good).unwrap();
    // the node is up and serving authorised clients
    assert!(latest(&good_cloud, Duration::from_secs(30)).is_some());
    let mut plain = peer(d, None, "intruder");
    let (clouds, replies) = intrude(&mut plain, INTRUSION);
    assert_eq!(
        clouds, 0,
        "an unauthenticated participant received the cloud"
    );
    assert_eq!(
        replies, 0,
        "an unauthenticated participant got a service reply"
    );
    assert_eq!(
        get_param(&get, "pose_margin"),
        ParameterValue::Double(POSE_MARGIN)
    );
    let x = tool_position(&tf);
    // exactly where the scene put it: no pose was accepted (1e-9: f64 round trip)
    for k in 0..3 {
        assert!((x[k] - TOOL_START[k]).abs() < 1e-9, "tool moved to {x:?}");
    }
    assert!(latest(&good_cloud, Duration::from_secs(5)).is_some());
}

#[test]
#[ignore = "DDS: run by scripts/ros_tests.sh inside unshare -n"]
fn client_without_grant_cannot_use_the_topic() {
    let (_node, d) = start_secure_node(62);
    let mut viewer = peer(d, ours("/viewer"), "viewer");
    // granted: the state topics reach it (encrypted)
    let count = try_subscribe::<UInt32>(
        &mut viewer,
        ("/adaptive_sph", "particle_count"),
        ("std_msgs", "UInt32"),
        reliable(10),
    )
    .unwrap();
    let n = latest(&count, Duration::from_secs(30)).expect("granted topic received");
    assert_eq!(n.data, 500);
    // not granted: its own participant refuses the endpoints
    let e = try_cloud_sub(&mut viewer)
        .err()
        .expect("cloud reader refused");
    assert!(e.contains("not allowed by security"), "{e}");
    let e = try_set_client(&mut viewer)
        .err()
        .expect("set_parameters refused");
    assert!(e.contains("not allowed by security"), "{e}");
    let e = try_pose_pub(&mut viewer, reliable(10))
        .err()
        .expect("pose writer refused");
    assert!(e.contains("not allowed by security"), "{e}");
}

#[test]
#[ignore = "DDS: run by scripts/ros_tests.sh inside unshare -n"]
fn participant_from_another_ca_gets_nothing_and_changes_nothing() {
    let (_node, d) = start_secure_node(63);
    let mut good = peer(d, ours("/teleop"), "teleop");
    let good_cloud = try_cloud_sub(&mut good).unwrap();
    let tf = tf_sub(&mut good, reliable(100));
    let get = try_get_client(&mut good).unwrap();
    assert!(latest(&good_cloud, Duration::from_secs(30)).is_some());
    // valid credentials, and permissions for everything, from a CA the node
    // does not trust: its own plugins allow every endpoint
    let mut rogue = peer(
        d,
        Some(enclave_dir(&keystores().other, "/teleop")),
        "teleop",
    );
    let (clouds, replies) = intrude(&mut rogue, INTRUSION);
    assert_eq!(clouds, 0, "a participant of another CA received the cloud");
    assert_eq!(
        replies, 0,
        "a participant of another CA got a service reply"
    );
    assert_eq!(
        get_param(&get, "pose_margin"),
        ParameterValue::Double(POSE_MARGIN)
    );
    let x = tool_position(&tf);
    for k in 0..3 {
        assert!((x[k] - TOOL_START[k]).abs() < 1e-9, "tool moved to {x:?}");
    }
}

/// Runs the node binary with security enforced on `keystore`; returns its
/// exit status and stderr. It must stop by itself (a start-up refusal).
fn node_binary(keystore: &Path) -> (Option<i32>, String) {
    let mut child = Command::new(env!("CARGO_BIN_EXE_adaptive_sph_node"))
        .args([
            "--scene",
            &scene_file(),
            "--ros-args",
            "--enclave",
            "/adaptive_sph",
        ])
        .env("ROS_SECURITY_ENABLE", "true")
        .env("ROS_SECURITY_STRATEGY", "Enforce")
        .env("ROS_SECURITY_KEYSTORE", keystore)
        .env("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
        .env("ROS_DOMAIN_ID", "64")
        .stderr(std::process::Stdio::piped())
        .stdout(std::process::Stdio::null())
        .spawn()
        .unwrap();
    let status = wait_for(Duration::from_secs(10), || child.try_wait().unwrap());
    if status.is_none() {
        let _ = child.kill();
    }
    let mut err = String::new();
    use std::io::Read;
    child
        .stderr
        .take()
        .unwrap()
        .read_to_string(&mut err)
        .unwrap();
    (status.and_then(|s| s.code()), err)
}

fn copy_keystore(name: &str) -> PathBuf {
    let dst = std::path::Path::new(env!("CARGO_TARGET_TMPDIR"))
        .join(format!("sph_sec_{name}_{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dst);
    let ok = Command::new("cp")
        .arg("-a")
        .arg(&keystores().ours)
        .arg(&dst)
        .status()
        .unwrap()
        .success();
    assert!(ok);
    dst
}

#[test]
#[ignore = "DDS: run by scripts/ros_tests.sh inside unshare -n"]
fn tampered_permissions_refused_at_start_of_node_binary() {
    let ks = copy_keystore("tampered");
    let f = enclave_dir(&ks, "/adaptive_sph").join("permissions.p7s");
    let text = std::fs::read_to_string(&f).unwrap();
    // widen a grant inside the signed part; the signature stays the old one
    let tampered = text.replacen("<topic>rt/tf</topic>", "<topic>rt/*</topic>", 1);
    assert_ne!(tampered, text);
    std::fs::write(&f, tampered).unwrap();
    let (code, err) = node_binary(&ks);
    assert_eq!(code, Some(2), "node did not refuse to start: {err}");
    assert!(
        err.contains("permissions.p7s") && err.contains("signature does not verify"),
        "{err}"
    );
    // and a missing key is named too
    let ks2 = copy_keystore("nokey");
    std::fs::remove_file(enclave_dir(&ks2, "/adaptive_sph").join("key.pem")).unwrap();
    let (code, err) = node_binary(&ks2);
    assert_eq!(code, Some(2), "{err}");
    assert!(err.contains("key.pem (private key)"), "{err}");
    // the untampered keystore starts (and is stopped by the timeout here)
    let (code, err) = node_binary(&keystores().ours);
    assert_eq!(code, None, "the valid keystore was refused: {err}");
    let _ = std::fs::remove_dir_all(&ks);
    let _ = std::fs::remove_dir_all(&ks2);
}
