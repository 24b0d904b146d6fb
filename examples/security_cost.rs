//! The cost of DDS Security on the cloud topic: a publisher participant
//! (enclave `/adaptive_sph`) and a subscriber participant (`/teleop`) in this
//! process exchange `sensor_msgs/PointCloud2` on `rt/adaptive_sph/particles`
//! with the node's QoS (best effort, keep last 1), plain and secured.
//!
//!   unshare -n bash -c 'ip link set lo up && cargo run --release --features security \
//!       --example security_cost -- --points 10000 --repeats 5'
//!
//! Per repeat and mode: latency = one-way delay (receive time − the stamp
//! set just before `publish`), median of 40 samples sent at 10 Hz;
//! throughput = clouds received per second while the publisher sends back to
//! back for 3 s (and the publisher's send rate). Prints one JSON line per
//! repeat and mode and then the medians over the repeats. `--only plain` or
//! `--only secure` runs one mode (tests/python/wire_check.py uses it). Needs `openssl`
//! for the keystore (made with scripts/make_keystore.sh in a temp dir).
//! Run it inside a private network namespace only.

use std::net::Ipv4Addr;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant, SystemTime, UNIX_EPOCH};

use adaptive_sph::ros::msgs::PointCloud2Fast;
use adaptive_sph::ros::security::{enclave_dir, secure_builder};
use ros2_client::qos::{Durability, History, Reliability};
use ros2_client::{Context, MessageTypeName, Name, Node, NodeName, NodeOptions, QosProfile};
use ros2_interfaces_jazzy_serde::builtin_interfaces::msg::Time;
use ros2_interfaces_jazzy_serde::sensor_msgs::msg::PointField;
use ros2_interfaces_jazzy_serde::std_msgs::msg::Header;
use rustdds::DomainParticipantBuilder;

fn node(domain: u16, enclave: Option<&Path>, name: &str) -> (Node, Context) {
    let mut b = DomainParticipantBuilder::new(domain).with_only_networks([Ipv4Addr::LOCALHOST]);
    if let Some(d) = enclave {
        b = secure_builder(b, d);
    }
    let ctx = Context::from_domain_participant(b.build().expect("participant")).unwrap();
    let n = ctx
        .new_node(
            NodeName::new("/", name).unwrap(),
            NodeOptions::new().enable_rosout(false),
        )
        .unwrap();
    (n, ctx)
}

fn qos() -> QosProfile {
    QosProfile::subscription_default()
        .reliability(Reliability::BestEffort)
        .durability(Durability::Volatile)
        .history(History::KeepLast { depth: 1 })
}

fn now_stamp() -> Time {
    let d = SystemTime::now().duration_since(UNIX_EPOCH).unwrap();
    Time {
        sec: d.as_secs() as i32,
        nanosec: d.subsec_nanos(),
    }
}

fn stamp_age(t: &Time) -> f64 {
    let d = SystemTime::now().duration_since(UNIX_EPOCH).unwrap();
    d.as_secs_f64() - (t.sec as f64 + t.nanosec as f64 * 1e-9)
}

/// x, y, z, speed float32: 16 bytes per point, like the node with `speed`.
fn cloud(points: usize) -> PointCloud2Fast {
    let fields = ["x", "y", "z", "speed"]
        .iter()
        .enumerate()
        .map(|(i, n)| PointField {
            name: n.to_string(),
            offset: 4 * i as u32,
            datatype: 7,
            count: 1,
        })
        .collect();
    let mut data = Vec::with_capacity(points * 16);
    for i in 0..points {
        for k in 0..4 {
            data.extend_from_slice(&((i * 4 + k) as f32 * 1e-4).to_le_bytes());
        }
    }
    PointCloud2Fast {
        header: Header {
            stamp: now_stamp(),
            frame_id: "world".into(),
        },
        height: 1,
        width: points as u32,
        fields,
        is_bigendian: false,
        point_step: 16,
        row_step: 16 * points as u32,
        data,
        is_dense: true,
    }
}

fn median(v: &mut [f64]) -> f64 {
    if v.is_empty() {
        return f64::NAN;
    }
    v.sort_by(|a, b| a.partial_cmp(b).unwrap());
    v[v.len() / 2]
}

struct Result1 {
    latency_ms: f64,
    received_per_s: f64,
    sent_per_s: f64,
}

fn run_once(points: usize, domain: u16, keystore: Option<&Path>) -> Result1 {
    let enc = |e: &str| keystore.map(|k| enclave_dir(k, e));
    let (mut pn, _pc) = node(domain, enc("/adaptive_sph").as_deref(), "adaptive_sph");
    let (mut sn, _sc) = node(domain, enc("/teleop").as_deref(), "teleop");
    let name = Name::new("/adaptive_sph", "particles").unwrap();
    let ty = MessageTypeName::new("sensor_msgs", "PointCloud2");
    let pt = pn.create_topic(&name, ty.clone(), &qos()).unwrap();
    let publisher = pn
        .create_publisher::<PointCloud2Fast>(&pt, Some(qos()))
        .unwrap();
    let st = sn.create_topic(&name, ty, &qos()).unwrap();
    let sub = sn
        .create_subscription::<PointCloud2Fast>(&st, Some(qos()))
        .unwrap();
    let received = Arc::new(AtomicUsize::new(0));
    let lat = Arc::new(Mutex::new(Vec::<f64>::new()));
    let stop = Arc::new(AtomicBool::new(false));
    let reader = {
        let (received, lat, stop) = (received.clone(), lat.clone(), stop.clone());
        std::thread::spawn(move || {
            while !stop.load(Ordering::SeqCst) {
                match sub.take() {
                    Ok(Some((m, _))) => {
                        assert_eq!(m.data.len(), points * 16, "cloud arrived whole");
                        lat.lock().unwrap().push(stamp_age(&m.header.stamp));
                        received.fetch_add(1, Ordering::SeqCst);
                    }
                    _ => std::thread::sleep(Duration::from_micros(200)),
                }
            }
        })
    };
    let mut msg = cloud(points);
    // matched: the first cloud arrives (discovery and, secured, the handshake)
    let t0 = Instant::now();
    while received.load(Ordering::SeqCst) == 0 {
        assert!(t0.elapsed() < Duration::from_secs(30), "no cloud in 30 s");
        msg.header.stamp = now_stamp();
        let _ = publisher.publish(msg.clone());
        std::thread::sleep(Duration::from_millis(100));
    }
    std::thread::sleep(Duration::from_millis(300));
    // latency: 40 clouds at 10 Hz
    lat.lock().unwrap().clear();
    for _ in 0..40 {
        msg.header.stamp = now_stamp();
        let _ = publisher.publish(msg.clone());
        std::thread::sleep(Duration::from_millis(100));
    }
    std::thread::sleep(Duration::from_millis(200));
    let mut l = lat.lock().unwrap().clone();
    let latency_ms = median(&mut l) * 1e3;
    // throughput: back to back for 3 s
    let before = received.load(Ordering::SeqCst);
    let t = Instant::now();
    let mut sent = 0usize;
    while t.elapsed() < Duration::from_secs(3) {
        msg.header.stamp = now_stamp();
        if publisher.publish(msg.clone()).is_ok() {
            sent += 1;
        }
    }
    let span = t.elapsed().as_secs_f64();
    std::thread::sleep(Duration::from_millis(300));
    let got = received.load(Ordering::SeqCst) - before;
    stop.store(true, Ordering::SeqCst);
    reader.join().unwrap();
    Result1 {
        latency_ms,
        received_per_s: got as f64 / span,
        sent_per_s: sent as f64 / span,
    }
}

/// One DDS mode.
#[derive(Clone, Copy, clap::ValueEnum)]
enum Mode {
    Plain,
    Secure,
}

#[derive(clap::Parser)]
struct Args {
    /// Points per cloud.
    #[arg(long, default_value_t = 10_000)]
    points: usize,
    /// Run one mode only (the wire check uses it).
    #[arg(long, value_enum)]
    only: Option<Mode>,
    /// Repeats per mode.
    #[arg(long, default_value_t = 5)]
    repeats: usize,
}

fn main() {
    let Args {
        points,
        only,
        repeats,
    } = clap::Parser::parse();
    let modes: Vec<bool> = match only {
        None => vec![false, true],
        Some(Mode::Plain) => vec![false],
        Some(Mode::Secure) => vec![true],
    };
    std::env::set_var("ROS_DISTRO", "jazzy");
    let ks: PathBuf = std::env::temp_dir().join(format!("sph_sec_cost_{}", std::process::id()));
    let ok = std::process::Command::new("bash")
        .arg(concat!(
            env!("CARGO_MANIFEST_DIR"),
            "/scripts/make_keystore.sh"
        ))
        .arg(&ks)
        .args(["--domain", "100-199", "--client", "/teleop"])
        .stdout(std::process::Stdio::null())
        .status()
        .expect("make_keystore.sh")
        .success();
    assert!(ok, "make_keystore.sh failed");
    let mut all: Vec<(bool, Result1)> = Vec::new();
    for r in 0..repeats {
        for &secure in &modes {
            let domain = 100 + (2 * r + secure as usize) as u16;
            let res = run_once(points, domain, secure.then_some(ks.as_path()));
            println!(
                "{{\"points\":{points},\"repeat\":{r},\"secure\":{secure},\"latency_ms\":{:.3},\"received_per_s\":{:.1},\"sent_per_s\":{:.1},\"received_MB_per_s\":{:.1}}}",
                res.latency_ms,
                res.received_per_s,
                res.sent_per_s,
                res.received_per_s * (points * 16) as f64 / 1e6
            );
            all.push((secure, res));
        }
    }
    for &secure in &modes {
        let pick = |f: fn(&Result1) -> f64| {
            let mut v: Vec<f64> = all
                .iter()
                .filter(|(s, _)| *s == secure)
                .map(|(_, r)| f(r))
                .collect();
            median(&mut v)
        };
        let rx = pick(|r| r.received_per_s);
        println!(
            "{{\"summary\":true,\"points\":{points},\"repeats\":{repeats},\"secure\":{secure},\"median_latency_ms\":{:.3},\"median_received_per_s\":{:.1},\"median_sent_per_s\":{:.1},\"median_received_MB_per_s\":{:.1}}}",
            pick(|r| r.latency_ms),
            rx,
            pick(|r| r.sent_per_s),
            rx * (points * 16) as f64 / 1e6
        );
    }
    let _ = std::fs::remove_dir_all(&ks);
}
