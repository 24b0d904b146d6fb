//! ROS name resolution: `~/x` (private), `x` (relative to the namespace),
//! `/x` (absolute), remapping rules, `__ns` and `__node`. Pure.

use super::args::Remap;

/// Resolves topic and service names for one node.
#[derive(Debug, Clone)]
pub struct NameResolver {
    namespace: String,
    node: String,
    remaps: Vec<Remap>,
}

fn valid_token(s: &str) -> bool {
    !s.is_empty()
        && !s.starts_with(|c: char| c.is_ascii_digit())
        && s.chars().all(|c| c.is_ascii_alphanumeric() || c == '_')
}

impl NameResolver {
    /// `remaps` may contain `__ns` and `__node`, which set the namespace and
    /// node name (last one wins).
    pub fn new(default_node: &str, remaps: &[Remap]) -> Result<NameResolver, String> {
        let mut namespace = "/".to_string();
        let mut node = default_node.to_string();
        let mut rules = Vec::new();
        for r in remaps {
            if r.node.as_deref().is_some_and(|n| n != default_node) {
                continue;
            }
            match r.from.as_str() {
                "__ns" => {
                    let ns = r.to.trim_end_matches('/');
                    let ns = if ns.is_empty() { "/" } else { ns };
                    if !ns.starts_with('/')
                        || !ns[1..].split('/').all(|t| ns == "/" || valid_token(t))
                    {
                        return Err(format!(
                            "__ns must be an absolute namespace such as /lab, got `{}`",
                            r.to
                        ));
                    }
                    namespace = ns.to_string();
                }
                "__node" | "__name" => {
                    if !valid_token(&r.to) {
                        return Err(format!(
                            "__node must be letters, digits and _, got `{}`",
                            r.to
                        ));
                    }
                    node = r.to.clone();
                }
                _ => rules.push(r.clone()),
            }
        }
        Ok(NameResolver {
            namespace,
            node,
            remaps: rules,
        })
    }

    pub fn namespace(&self) -> &str {
        &self.namespace
    }

    pub fn node_name(&self) -> &str {
        &self.node
    }

    /// `/ns/node`.
    pub fn fqn(&self) -> String {
        if self.namespace == "/" {
            format!("/{}", self.node)
        } else {
            format!("{}/{}", self.namespace, self.node)
        }
    }

    /// Expands `~`, relative and absolute names to an absolute name.
    pub fn expand(&self, name: &str) -> String {
        if name == "~" {
            self.fqn()
        } else if let Some(rest) = name.strip_prefix("~/") {
            format!("{}/{}", self.fqn(), rest)
        } else if name.starts_with('/') {
            name.to_string()
        } else if self.namespace == "/" {
            format!("/{name}")
        } else {
            format!("{}/{}", self.namespace, name)
        }
    }

    /// The absolute name after remapping (first matching rule wins).
    pub fn resolve(&self, name: &str) -> String {
        let abs = self.expand(name);
        for r in &self.remaps {
            if self.expand(&r.from) == abs {
                return self.expand(&r.to);
            }
        }
        abs
    }
}

/// `/a/b/c` → (`/a/b`, `c`); `/c` → (`/`, `c`).
pub fn split_name(abs: &str) -> (String, String) {
    match abs.rsplit_once('/') {
        Some(("", base)) => ("/".to_string(), base.to_string()),
        Some((dir, base)) => (dir.to_string(), base.to_string()),
        None => ("/".to_string(), abs.to_string()),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn rm(from: &str, to: &str) -> Remap {
        Remap {
            node: None,
            from: from.into(),
            to: to.into(),
        }
    }

    #[test]
    fn private_relative_absolute() {
        let r = NameResolver::new("adaptive_sph", &[]).unwrap();
        assert_eq!(r.fqn(), "/adaptive_sph");
        assert_eq!(r.resolve("~/particles"), "/adaptive_sph/particles");
        assert_eq!(r.resolve("/diagnostics"), "/diagnostics");
        assert_eq!(r.resolve("x"), "/x");
        let r = NameResolver::new(
            "adaptive_sph",
            &[rm("__ns", "/lab/"), rm("__node", "fluid")],
        )
        .unwrap();
        assert_eq!(r.fqn(), "/lab/fluid");
        assert_eq!(
            r.resolve("~/tools/stylus/pose"),
            "/lab/fluid/tools/stylus/pose"
        );
        assert_eq!(r.resolve("x"), "/lab/x");
    }

    #[test]
    fn remapping() {
        let r = NameResolver::new(
            "adaptive_sph",
            &[
                rm("~/particles", "/cloud"),
                rm("/diagnostics", "diag"),
                rm("kernel_radius", "h"),
            ],
        )
        .unwrap();
        assert_eq!(r.resolve("~/particles"), "/cloud");
        assert_eq!(r.resolve("/diagnostics"), "/diag");
        assert_eq!(r.resolve("~/kernel_radius"), "/adaptive_sph/kernel_radius");
        let r =
            NameResolver::new("adaptive_sph", &[rm("/adaptive_sph/particles", "points")]).unwrap();
        assert_eq!(r.resolve("~/particles"), "/points");
        let other = Remap {
            node: Some("other".into()),
            from: "~/particles".into(),
            to: "/x".into(),
        };
        let r = NameResolver::new("adaptive_sph", &[other]).unwrap();
        assert_eq!(r.resolve("~/particles"), "/adaptive_sph/particles");
    }

    #[test]
    fn bad_names() {
        assert!(NameResolver::new("n", &[rm("__ns", "lab")]).is_err());
        assert!(NameResolver::new("n", &[rm("__node", "a-b")]).is_err());
        assert_eq!(split_name("/a/b/c"), ("/a/b".into(), "c".into()));
        assert_eq!(split_name("/c"), ("/".into(), "c".into()));
    }
}
