//! `adaptive_sph_node`: the ROS 2 node. See docs/node.md.

use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;

use adaptive_sph::ros::{self, args::USAGE, node::fail, NodeConfig};

fn main() {
    let argv: Vec<String> = std::env::args().skip(1).collect();
    let (cfg, warnings) = NodeConfig::from_args_and_env(&argv).unwrap_or_else(|e| fail(e));
    let level = match cfg
        .cli
        .log_level
        .as_deref()
        .map(str::to_ascii_lowercase)
        .as_deref()
    {
        Some("debug") => "debug",
        Some("warn") => "warn",
        Some("error") | Some("fatal") => "error",
        _ => "info",
    };
    // ros2-client and rustdds are chatty at info; keep them to errors
    // (the no-multicast and self-discovery warnings on loopback are harmless).
    let filter = format!(
        "warn,adaptive_sph={level},adaptive_sph_node={level},rustdds=error,ros2_client=error"
    );
    env_logger::Builder::from_env(env_logger::Env::default().default_filter_or(filter))
        .format_timestamp_millis()
        .init();
    if cfg.cli.help {
        println!("{USAGE}");
        return;
    }
    if let Some(dir) = &cfg.cli.dump_cdr {
        ros::node::dump_cdr(dir).unwrap_or_else(|e| fail(e));
        return;
    }
    for w in warnings {
        log::warn!("{w}");
    }
    let stop = Arc::new(AtomicBool::new(false));
    {
        let stop = stop.clone();
        ctrlc::set_handler(move || stop.store(true, Ordering::SeqCst)).unwrap_or_else(|e| fail(e));
    }
    if let Err(e) = ros::run(cfg, stop) {
        fail(format!("{e:#}"));
    }
}
