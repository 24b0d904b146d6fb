//! The shipped params file (config/adaptive_sph.yaml) and the README's
//! parameter table, rendered from [`PARAMS`] so that neither is written by
//! hand; tests/params_docs.rs fails when the files differ from this.

use super::{Access, NodeParams, ParamInfo, ParamValue, Source, PARAMS};
use crate::Scene;

/// How to bring both files up to date.
pub const REGENERATE: &str = "cargo run --example print_params -- write";
/// The README's parameter table sits between these lines.
pub const README_BEGIN: &str = "<!-- params:begin -->";
pub const README_END: &str = "<!-- params:end -->";

/// Both files show the defaults of the embedded `default` scene.
fn defaults() -> NodeParams {
    NodeParams::from_scene(&Scene::default_scene(), "default")
}

/// A value as YAML flow text that `yaml_to_param` reads back as the
/// same value (doubles keep their `.0`, strings are quoted when needed).
pub fn yaml_value(v: &ParamValue) -> String {
    fn list<T>(a: &[T], f: impl Fn(&T) -> String) -> String {
        format!("[{}]", a.iter().map(f).collect::<Vec<_>>().join(", "))
    }
    fn double(x: f64) -> String {
        match x {
            x if x.is_nan() => ".nan".into(),
            x if x.is_infinite() => if x > 0.0 { ".inf" } else { "-.inf" }.into(),
            x => format!("{x:?}"),
        }
    }
    fn string(s: &str) -> String {
        let y = serde_yaml::to_string(s).expect("a string serialises");
        y.trim_end_matches('\n').to_string()
    }
    match v {
        ParamValue::NotSet => "~".into(),
        ParamValue::Boolean(b) => b.to_string(),
        ParamValue::Integer(i) => i.to_string(),
        ParamValue::Double(x) => double(*x),
        ParamValue::String(s) => string(s),
        ParamValue::ByteArray(a) => list(a, |b| b.to_string()),
        ParamValue::BooleanArray(a) => list(a, |b| b.to_string()),
        ParamValue::IntegerArray(a) => list(a, |i| i.to_string()),
        ParamValue::DoubleArray(a) => list(a, |x| double(*x)),
        ParamValue::StringArray(a) => list(a, |s| string(s)),
    }
}

/// The values a parameter takes, `code` wrapping each name: `[0, 600]`,
/// `> 0`, `off, paper`; empty when only the type limits it.
fn values_text(p: &ParamInfo, code: fn(&str) -> String) -> String {
    let names = |all: &[&str]| all.iter().map(|s| code(s)).collect::<Vec<_>>().join(", ");
    match p.access {
        Access::Bool { .. } => String::new(),
        Access::Integer { lo, hi, .. } if hi == i64::MAX => format!(">= {lo}"),
        Access::Integer { lo, hi, .. } => format!("[{lo}, {hi}]"),
        Access::Double { range, .. } => range.text(),
        Access::Text { non_empty, .. } => if non_empty { "not empty" } else { "" }.into(),
        Access::Choice { choices, .. } => format!("one of {}", names(&choices())),
        Access::Vector3 { .. } => "finite".into(),
        Access::Names { allowed, .. } => format!("any of {}", names(allowed)),
    }
}

/// config/adaptive_sph.yaml: every parameter at its default, one per line
/// with its meaning, units and values as a comment.
pub fn yaml() -> String {
    let d = defaults();
    let read_only: Vec<&str> = PARAMS
        .iter()
        .filter(|p| p.read_only.is_some())
        .map(|p| p.name)
        .collect();
    let mut out = format!(
        "# adaptive_sph_node: every parameter at its default (embedded `default` scene).\n\
         # Use with: adaptive_sph_node --ros-args --params-file config/adaptive_sph.yaml\n\
         # Read-only at run time: {}.\n\
         # Generated from the declaration in src/live/params.rs; regenerate with\n\
         #   {REGENERATE}\n\
         /**:\n  ros__parameters:\n",
        read_only.join(", ")
    );
    for p in PARAMS {
        let mut comment = p.meaning.to_string();
        if p.units != "-" {
            comment += &format!(" [{}]", p.units);
        }
        let values = values_text(p, |s| s.to_string());
        if !values.is_empty() {
            comment += &format!("; {values}");
        }
        let kv = format!("    {}: {}", p.name, yaml_value(&p.get(&d)));
        // the comments line up in one column unless the value is long
        out += &format!("{kv:<29} # {comment}\n");
    }
    out
}

/// The README's parameter table: the lines between [`README_BEGIN`] and
/// [`README_END`].
pub fn readme_table() -> String {
    let d = defaults();
    let cell = |s: &str| s.replace('|', "\\|");
    let code = |s: &str| format!("`{s}`");
    let mut out = format!(
        "<!-- generated from src/live/params.rs: {REGENERATE} -->\n\
         | name | type | default | units | values | meaning | run time |\n\
         |---|---|---|---|---|---|---|\n"
    );
    for p in PARAMS {
        let mut default = code(&yaml_value(&p.get(&d)));
        if p.default == Source::Scene {
            default += " (*scene*)";
        }
        let units = match p.units {
            "-" => "–".to_string(),
            u => u.replace("^2", "²").replace("^3", "³"),
        };
        let values = match values_text(p, code) {
            v if v.is_empty() => "–".to_string(),
            v => v,
        };
        let mut meaning = p.meaning.to_string();
        if !p.note.is_empty() {
            meaning += &format!("; {}", p.note);
        }
        let run_time = if p.read_only.is_some() {
            "read-only"
        } else {
            "yes"
        };
        out += &format!(
            "| `{}` | {} | {default} | {units} | {} | {} | {run_time} |\n",
            p.name,
            p.ty(),
            cell(&values),
            cell(&meaning),
        );
    }
    // every ROS node's own, held by the parameter services (src/ros/services)
    out += "| `use_sim_time` | bool | `false` | – | – | every ROS node's; held, the simulation keeps its own clock | yes |\n";
    out
}

/// Where the block between the README's markers is: from the line after
/// [`README_BEGIN`] to the start of the [`README_END`] line.
fn block_range(readme: &str) -> Result<std::ops::Range<usize>, String> {
    let begin = readme
        .find(README_BEGIN)
        .ok_or_else(|| format!("no `{README_BEGIN}` line"))?;
    let start = readme[begin..]
        .find('\n')
        .map(|i| begin + i + 1)
        .ok_or_else(|| format!("nothing after `{README_BEGIN}`"))?;
    let end = readme[start..]
        .find(README_END)
        .map(|i| start + i)
        .ok_or_else(|| format!("no `{README_END}` line after `{README_BEGIN}`"))?;
    Ok(start..end)
}

/// The text between the README's markers.
pub fn readme_block(readme: &str) -> Result<&str, String> {
    Ok(&readme[block_range(readme)?])
}

/// `readme` with the block between the markers replaced by [`readme_table`].
pub fn splice_readme(readme: &str) -> Result<String, String> {
    let r = block_range(readme)?;
    Ok(format!(
        "{}{}{}",
        &readme[..r.start],
        readme_table(),
        &readme[r.end..]
    ))
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The rendered file reads back as every parameter at its default
    /// (through the node's params-file reader, so only with the node).
    #[cfg(feature = "ros")]
    #[test]
    fn yaml_reads_back_as_the_defaults() {
        let got = crate::ros::args::parse_params_file(&yaml(), "/adaptive_sph").unwrap();
        let want: Vec<(String, ParamValue)> = defaults()
            .values()
            .into_iter()
            .map(|(n, v)| (n.to_string(), v))
            .collect();
        assert_eq!(got, want);
    }

    #[test]
    fn awkward_values_survive_yaml() {
        use ParamValue as V;
        for v in [
            V::String("yes".into()),
            V::String("1.5".into()),
            V::String("a #b".into()),
            V::String(String::new()),
            V::Double(1e-7),
            V::Double(-3.0),
            V::DoubleArray(vec![0.0, 1e20]),
            V::StringArray(vec!["x: y".into()]),
        ] {
            let text = yaml_value(&v);
            assert_eq!(
                crate::live::params::parse_param_value(&text).unwrap(),
                v,
                "{text}"
            );
        }
    }

    #[test]
    fn readme_block_is_found_and_replaced() {
        let readme = format!("intro\n{README_BEGIN}\nold\n{README_END}\nrest\n");
        assert_eq!(readme_block(&readme).unwrap(), "old\n");
        let new = splice_readme(&readme).unwrap();
        assert_eq!(readme_block(&new).unwrap(), readme_table());
        assert!(new.starts_with("intro\n") && new.ends_with(&format!("{README_END}\nrest\n")));
        assert!(readme_block("no markers").is_err());
    }
}
