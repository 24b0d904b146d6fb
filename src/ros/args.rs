//! Command line (`--scene`, `--ros-args -p/-r/--params-file`), params files
//! and the ROS environment variables. Pure: no DDS.

use crate::live::params::ParamValue;
use crate::live::params::{parse_param_value, yaml_to_param};
use serde_yaml::Value;

/// One remapping rule `[node:]from:=to`.
#[derive(Debug, Clone, PartialEq)]
pub struct Remap {
    /// Only for the node with this name (`node:from:=to`).
    pub node: Option<String>,
    pub from: String,
    pub to: String,
}

/// What the command line asked for.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct CliArgs {
    /// `--scene <file|name>`.
    pub scene: Option<String>,
    /// `-p name:=value`, in order.
    pub params: Vec<(String, ParamValue)>,
    /// `--params-file file`, in order.
    pub params_files: Vec<String>,
    /// `-r from:=to` (including `__ns` and `__node`).
    pub remaps: Vec<Remap>,
    /// `--log-level`.
    pub log_level: Option<String>,
    /// `--enclave /name` (`-e`): the DDS Security enclave.
    pub enclave: Option<String>,
    /// `--dump-cdr DIR`: write sample CDR payloads and exit.
    pub dump_cdr: Option<String>,
    /// `-h`/`--help`.
    pub help: bool,
}

pub const USAGE: &str = "usage: adaptive_sph_node [--scene <file|name>] [--dump-cdr DIR] \
[--ros-args [-p name:=value]... [--params-file file.yaml]... [-r from:=to]... \
[-r __ns:=/ns] [-r __node:=name] [--log-level level] [--enclave /name] [--]]";

fn split_assign(s: &str, what: &str) -> Result<(String, String), String> {
    match s.split_once(":=") {
        Some((a, b)) if !a.is_empty() => Ok((a.to_string(), b.to_string())),
        _ => Err(format!("{what} `{s}` must have the form name:=value")),
    }
}

/// Parses the arguments after the program name.
pub fn parse_args<S: AsRef<str>>(args: &[S]) -> Result<CliArgs, String> {
    let mut out = CliArgs::default();
    let mut ros = false;
    let mut i = 0;
    let next = |i: &mut usize, flag: &str| -> Result<String, String> {
        *i += 1;
        args.get(*i)
            .map(|s| s.as_ref().to_string())
            .ok_or_else(|| format!("{flag} needs a value"))
    };
    while i < args.len() {
        let a = args[i].as_ref();
        if ros {
            match a {
                "--" => ros = false,
                "--ros-args" => {}
                "-p" | "--param" => {
                    let v = next(&mut i, a)?;
                    let (name, value) = split_assign(&v, "parameter")?;
                    out.params.push((name, parse_param_value(&value)?));
                }
                "-r" | "--remap" => {
                    let v = next(&mut i, a)?;
                    let (from, to) = split_assign(&v, "remapping")?;
                    let (node, from) = match from.split_once(':') {
                        Some((n, f)) if !n.is_empty() && !f.is_empty() => {
                            (Some(n.to_string()), f.to_string())
                        }
                        _ => (None, from),
                    };
                    out.remaps.push(Remap { node, from, to });
                }
                "--params-file" => out.params_files.push(next(&mut i, a)?),
                "--log-level" => out.log_level = Some(next(&mut i, a)?),
                "-e" | "--enclave" => out.enclave = Some(next(&mut i, a)?),
                "--enable-rosout-logs"
                | "--disable-rosout-logs"
                | "--enable-stdout-logs"
                | "--disable-stdout-logs"
                | "--enable-external-lib-logs"
                | "--disable-external-lib-logs" => {}
                other => return Err(format!("unknown ROS argument `{other}`")),
            }
        } else {
            match a {
                "--ros-args" => ros = true,
                "-h" | "--help" => out.help = true,
                "--scene" => out.scene = Some(next(&mut i, a)?),
                "--dump-cdr" => out.dump_cdr = Some(next(&mut i, a)?),
                s if s.starts_with("--scene=") => {
                    out.scene = Some(s["--scene=".len()..].to_string())
                }
                other => return Err(format!("unknown argument `{other}`\n{USAGE}")),
            }
        }
        i += 1;
    }
    Ok(out)
}

fn flatten(prefix: &str, v: &Value, out: &mut Vec<(String, ParamValue)>) -> Result<(), String> {
    if let Value::Mapping(m) = v {
        for (k, v) in m {
            let k = k
                .as_str()
                .ok_or_else(|| format!("non-string key under `{prefix}`"))?;
            let name = if prefix.is_empty() {
                k.to_string()
            } else {
                format!("{prefix}.{k}")
            };
            flatten(&name, v, out)?;
        }
        Ok(())
    } else {
        out.push((
            prefix.to_string(),
            yaml_to_param(v).map_err(|e| format!("parameter `{prefix}`: {e}"))?,
        ));
        Ok(())
    }
}

/// Whether a params-file node key (`/**`, `adaptive_sph`, `/ns/adaptive_sph`,
/// `/**/adaptive_sph`) applies to the node with fully qualified name `fqn`.
pub fn node_key_matches(key: &str, fqn: &str) -> bool {
    let key = key.trim();
    let bare = fqn.trim_start_matches('/');
    let base = fqn.rsplit('/').next().unwrap_or(fqn);
    key == "/**" || key == "**" || key == fqn || key == bare || key == format!("/**/{base}") || {
        // a bare node name matches a node in the root namespace
        !key.contains('/') && key == base && bare == base
    }
}

/// The parameters a params file sets for node `fqn`, in file order.
pub fn parse_params_file(text: &str, fqn: &str) -> Result<Vec<(String, ParamValue)>, String> {
    let doc: Value = serde_yaml::from_str(text).map_err(|e| format!("not valid YAML: {e}"))?;
    let top = doc
        .as_mapping()
        .ok_or("the top level must be a mapping of node names")?;
    let mut out = Vec::new();
    for (k, v) in top {
        let key = k.as_str().ok_or("node keys must be strings")?;
        if !node_key_matches(key, fqn) {
            continue;
        }
        let params = v
            .as_mapping()
            .and_then(|m| m.get("ros__parameters"))
            .ok_or_else(|| format!("`{key}` must hold a `ros__parameters` mapping"))?;
        if !params.is_mapping() {
            return Err(format!("`{key}: ros__parameters` must be a mapping"));
        }
        flatten("", params, &mut out)?;
    }
    Ok(out)
}

/// Which peers discovery may reach (ROS_AUTOMATIC_DISCOVERY_RANGE).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum DiscoveryRange {
    /// No discovery with other processes: loopback only, no same-host SPDP.
    Off,
    /// Same host only: the participant uses the loopback interface only.
    Localhost,
    /// Every interface (the default).
    Subnet,
}

impl DiscoveryRange {
    pub fn name(&self) -> &'static str {
        match self {
            DiscoveryRange::Off => "OFF",
            DiscoveryRange::Localhost => "LOCALHOST",
            DiscoveryRange::Subnet => "SUBNET",
        }
    }
}

/// Discovery range from ROS_AUTOMATIC_DISCOVERY_RANGE and the deprecated
/// ROS_LOCALHOST_ONLY (which, when `1`, wins, as in Jazzy's rcl). Returns the
/// range and an optional warning.
pub fn discovery_range(
    range: Option<&str>,
    localhost_only: Option<&str>,
) -> Result<(DiscoveryRange, Option<String>), String> {
    if localhost_only.map(str::trim) == Some("1") {
        return Ok((
            DiscoveryRange::Localhost,
            Some(
                "ROS_LOCALHOST_ONLY is deprecated; use ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST"
                    .into(),
            ),
        ));
    }
    match range.map(str::trim).unwrap_or("") {
        "" | "SUBNET" | "SYSTEM_DEFAULT" => Ok((DiscoveryRange::Subnet, None)),
        "LOCALHOST" => Ok((DiscoveryRange::Localhost, None)),
        "OFF" => Ok((DiscoveryRange::Off, None)),
        other => Err(format!(
            "ROS_AUTOMATIC_DISCOVERY_RANGE must be SUBNET, LOCALHOST, OFF or SYSTEM_DEFAULT, got `{other}`"
        )),
    }
}

/// ROS_DOMAIN_ID: unset or empty means 0; otherwise 0..=232.
pub fn domain_id(v: Option<&str>) -> Result<u16, String> {
    match v.map(str::trim) {
        None | Some("") => Ok(0),
        Some(s) => match s.parse::<u16>() {
            Ok(d) if d <= 232 => Ok(d),
            _ => Err(format!(
                "ROS_DOMAIN_ID must be an integer in [0, 232], got `{s}`"
            )),
        },
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ros_args_are_parsed() {
        let a = parse_args(&[
            "--scene",
            "dam_break",
            "--ros-args",
            "-p",
            "dt:=0.002",
            "-p",
            "adaptive:=false",
            "-p",
            "gravity:=[0.0, 0.0, -1.0]",
            "-p",
            "frame_id:=map",
            "--params-file",
            "x.yaml",
            "-r",
            "__ns:=/lab",
            "-r",
            "__node:=fluid",
            "-r",
            "adaptive_sph:~/particles:=/cloud",
            "--log-level",
            "debug",
        ])
        .unwrap();
        assert_eq!(a.scene.as_deref(), Some("dam_break"));
        assert_eq!(a.params[0], ("dt".into(), ParamValue::Double(0.002)));
        assert_eq!(a.params[1], ("adaptive".into(), ParamValue::Boolean(false)));
        assert_eq!(
            a.params[2],
            (
                "gravity".into(),
                ParamValue::DoubleArray(vec![0.0, 0.0, -1.0])
            )
        );
        assert_eq!(
            a.params[3],
            ("frame_id".into(), ParamValue::String("map".into()))
        );
        assert_eq!(a.params_files, vec!["x.yaml".to_string()]);
        assert_eq!(
            a.remaps[0],
            Remap {
                node: None,
                from: "__ns".into(),
                to: "/lab".into()
            }
        );
        assert_eq!(
            a.remaps[2],
            Remap {
                node: Some("adaptive_sph".into()),
                from: "~/particles".into(),
                to: "/cloud".into()
            }
        );
        assert_eq!(a.log_level.as_deref(), Some("debug"));
        assert_eq!(a.enclave, None);
        let a = parse_args(&["--ros-args", "--enclave", "/lab/fluid"]).unwrap();
        assert_eq!(a.enclave.as_deref(), Some("/lab/fluid"));
        let a = parse_args(&["--ros-args", "-e", "/x"]).unwrap();
        assert_eq!(a.enclave.as_deref(), Some("/x"));
        assert!(parse_args(&["--ros-args", "--enclave"]).is_err());
    }

    #[test]
    fn bad_arguments_are_refused() {
        assert!(parse_args(&["--bogus"]).is_err());
        assert!(parse_args(&["--ros-args", "-p", "dt"]).is_err());
        assert!(parse_args(&["--ros-args", "-p"]).is_err());
        assert!(parse_args(&["--ros-args", "--what"]).is_err());
        // `--` ends the ROS section
        let a = parse_args(&["--ros-args", "-p", "seed:=3", "--", "--scene=x"]).unwrap();
        assert_eq!(a.scene.as_deref(), Some("x"));
        assert_eq!(a.params[0].1, ParamValue::Integer(3));
    }

    #[test]
    fn params_file_matches_node_keys() {
        let text = "/**:\n  ros__parameters:\n    dt: 0.001\n    frame_id: world\nadaptive_sph:\n  ros__parameters:\n    dt: 0.002\n    nested: {a: 1}\nother:\n  ros__parameters:\n    dt: 9.0\n";
        let p = parse_params_file(text, "/adaptive_sph").unwrap();
        assert_eq!(
            p,
            vec![
                ("dt".into(), ParamValue::Double(0.001)),
                ("frame_id".into(), ParamValue::String("world".into())),
                ("dt".into(), ParamValue::Double(0.002)),
                ("nested.a".into(), ParamValue::Integer(1)),
            ]
        );
        // in a namespace, the bare name no longer matches; the full name does
        let p = parse_params_file(text, "/lab/adaptive_sph").unwrap();
        assert_eq!(p.len(), 2);
        let p = parse_params_file(
            "/lab/adaptive_sph:\n  ros__parameters: {seed: 4}\n",
            "/lab/adaptive_sph",
        )
        .unwrap();
        assert_eq!(p, vec![("seed".into(), ParamValue::Integer(4))]);
        assert!(parse_params_file("/**: {dt: 1}", "/adaptive_sph").is_err());
        assert!(parse_params_file("- 1", "/adaptive_sph").is_err());
    }

    #[test]
    fn environment() {
        assert_eq!(domain_id(None).unwrap(), 0);
        assert_eq!(domain_id(Some(" 7 ")).unwrap(), 7);
        assert!(domain_id(Some("300")).is_err());
        assert!(domain_id(Some("x")).is_err());
        assert_eq!(
            discovery_range(None, None).unwrap().0,
            DiscoveryRange::Subnet
        );
        assert_eq!(
            discovery_range(Some("LOCALHOST"), None).unwrap().0,
            DiscoveryRange::Localhost
        );
        assert_eq!(
            discovery_range(Some("OFF"), None).unwrap().0,
            DiscoveryRange::Off
        );
        let (r, w) = discovery_range(Some("SUBNET"), Some("1")).unwrap();
        assert_eq!(r, DiscoveryRange::Localhost);
        assert!(w.is_some());
        assert_eq!(
            discovery_range(None, Some("0")).unwrap().0,
            DiscoveryRange::Subnet
        );
        assert!(discovery_range(Some("LAN"), None).is_err());
    }
}
