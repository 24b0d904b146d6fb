//! Scene files (YAML, serde): container, fluid blocks, solver parameters,
//! which terms are on, tools, seed. Embedded scenes ship in config/scenes/.

use crate::params::AdaptParams;
use crate::params::{ParamError, SolverParams, Terms};
use nalgebra::{Isometry3, Quaternion, Translation3, UnitQuaternion, Vector3};
use serde::{Deserialize, Serialize};
use std::path::Path;
use thiserror::Error;

mod path;
pub use path::{Keyframe, ToolPath};

/// Scenes compiled into the binaries (name, YAML text).
pub const BUILTIN_SCENES: &[(&str, &str)] = &[
    ("default", include_str!("../config/scenes/default.yaml")),
    ("paper_box", include_str!("../config/scenes/paper_box.yaml")),
    ("dam_break", include_str!("../config/scenes/dam_break.yaml")),
    (
        "dam_break_27k",
        include_str!("../config/scenes/dam_break_27k.yaml"),
    ),
    (
        "dam_break_tall",
        include_str!("../config/scenes/dam_break_tall.yaml"),
    ),
    (
        "hydrostatic",
        include_str!("../config/scenes/hydrostatic.yaml"),
    ),
    ("stirring", include_str!("../config/scenes/stirring.yaml")),
];

/// Why a scene could not be loaded.
#[derive(Debug, Error)]
pub enum SceneError {
    /// The text is not a valid scene document (syntax, unknown or
    /// mistyped field); the message names the field and the location.
    #[error("{source_name}: {message}")]
    Parse {
        source_name: String,
        message: String,
    },
    /// A field has a value outside its valid range.
    #[error("{source_name}: {error}")]
    Invalid {
        source_name: String,
        error: ParamError,
    },
    #[error("cannot read scene file {path}: {message}")]
    Io { path: String, message: String },
    #[error("unknown scene `{0}`: not a built-in scene ({1}) and no such file")]
    Unknown(String, String),
}

/// An axis-aligned box [min, max] in metres (world frame, z up).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Aabb {
    /// Minimum corner [m].
    pub min: [f64; 3],
    /// Maximum corner [m].
    pub max: [f64; 3],
}

impl Aabb {
    pub fn lo(&self) -> Vector3<f64> {
        Vector3::from(self.min)
    }
    pub fn hi(&self) -> Vector3<f64> {
        Vector3::from(self.max)
    }
}

/// The fluid: one spacing for all blocks, and the blocks it fills initially.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct FluidSpec {
    /// Initial particle spacing dx [m]; h = solver.h_factor · dx.
    pub spacing: f64,
    /// Regions filled with a cubic lattice: in each, round((max − min)/dx)
    /// particles per axis at min + (i + ½)·dx.
    pub blocks: Vec<Aabb>,
}

/// A rigid tool's shape, in its own frame (origin at the centre, axis z).
/// In YAML: `{type: sphere, radius: 0.05}`, `{type: box, half_extents: [..]}`,
/// `{type: capsule, radius: .., half_length: ..}`, `{type: cylinder, ..}`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(tag = "type", rename_all = "snake_case", deny_unknown_fields)]
pub enum ToolShape {
    /// Sphere of `radius` [m].
    Sphere { radius: f64 },
    /// Box of `half_extents` [m].
    Box { half_extents: [f64; 3] },
    /// Capsule: a cylinder of `radius` and `half_length` along z, with
    /// hemispherical caps [m].
    Capsule { radius: f64, half_length: f64 },
    /// Closed cylinder of `radius` and `half_length` along z [m].
    Cylinder { radius: f64, half_length: f64 },
}

/// A kinematic tool (end effector, haptic stylus): its surface becomes
/// boundary particles that move with its pose.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ToolSpec {
    /// Name, used in topic names: letters, digits and `_`.
    pub name: String,
    /// Shape and size.
    pub shape: ToolShape,
    /// Initial position of the tool frame [m].
    #[serde(default)]
    pub position: [f64; 3],
    /// Initial orientation, quaternion [x, y, z, w] (ROS order).
    #[serde(default = "identity_quat")]
    pub orientation: [f64; 4],
    /// A scripted path the tool follows in simulated time (offline runs;
    /// the node until a pose arrives on the tool's topic). None: it stays.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub path: Option<ToolPath>,
}

fn identity_quat() -> [f64; 4] {
    [0.0, 0.0, 0.0, 1.0]
}

fn default_gravity() -> [f64; 3] {
    [0.0, 0.0, -9.81]
}

/// A complete scene.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Scene {
    /// Scene name.
    pub name: String,
    /// One line saying what the scene is for.
    #[serde(default)]
    pub description: String,
    /// The closed container: fluid never leaves it.
    pub container: Aabb,
    /// Initial fluid.
    pub fluid: FluidSpec,
    /// Solver parameters (missing fields take their defaults).
    #[serde(default)]
    pub solver: SolverParams,
    /// Which terms are on.
    #[serde(default)]
    pub terms: Terms,
    /// Gravity [m/s²]. Default (0, 0, −9.81).
    #[serde(default = "default_gravity")]
    pub gravity: [f64; 3],
    /// Tools.
    #[serde(default)]
    pub tools: Vec<ToolSpec>,
    /// Adaptive particle count (off unless `adaptation.enabled`).
    #[serde(default)]
    pub adaptation: AdaptParams,
    /// Seed for every random choice (vanishing particles, insertion).
    #[serde(default)]
    pub seed: u64,
}

fn err(field: impl Into<String>, reason: impl Into<String>) -> ParamError {
    ParamError::new(field, reason)
}

fn finite3(field: &str, v: &[f64; 3]) -> Result<(), ParamError> {
    if v.iter().all(|x| x.is_finite()) {
        Ok(())
    } else {
        Err(err(field, format!("must be finite, got {v:?}")))
    }
}

impl ToolSpec {
    /// Initial pose as an isometry (orientation normalised): the path's
    /// pose at t = 0 when the tool has one, else `position`/`orientation`.
    pub fn pose(&self) -> Isometry3<f64> {
        if let Some(p) = &self.path {
            return p.pose_at(0.0);
        }
        let [x, y, z, w] = self.orientation;
        let q = UnitQuaternion::from_quaternion(Quaternion::new(w, x, y, z));
        Isometry3::from_parts(Translation3::from(Vector3::from(self.position)), q)
    }

    /// Radius of the smallest sphere around the tool origin holding the tool [m].
    pub fn bounding_radius(&self) -> f64 {
        match self.shape {
            ToolShape::Sphere { radius } => radius,
            ToolShape::Box { half_extents } => Vector3::from(half_extents).norm(),
            ToolShape::Capsule {
                radius,
                half_length,
            } => radius + half_length,
            ToolShape::Cylinder {
                radius,
                half_length,
            } => (radius * radius + half_length * half_length).sqrt(),
        }
    }

    fn validate(&self, k: usize) -> Result<(), ParamError> {
        let f = |s: &str| format!("tools[{k}].{s}");
        if self.name.is_empty()
            || !self
                .name
                .chars()
                .all(|c| c.is_ascii_alphanumeric() || c == '_')
        {
            return Err(err(
                f("name"),
                format!("must be letters, digits or _, got `{}`", self.name),
            ));
        }
        let pos = |field: &str, v: f64| {
            if v.is_finite() && v > 0.0 {
                Ok(())
            } else {
                Err(err(
                    f(field),
                    format!("must be a finite number > 0, got {v}"),
                ))
            }
        };
        match self.shape {
            ToolShape::Sphere { radius } => pos("shape.radius", radius)?,
            ToolShape::Box { half_extents } => {
                for v in half_extents {
                    pos("shape.half_extents", v)?;
                }
            }
            ToolShape::Capsule {
                radius,
                half_length,
            } => {
                pos("shape.radius", radius)?;
                pos("shape.half_length", half_length)?;
            }
            ToolShape::Cylinder {
                radius,
                half_length,
            } => {
                pos("shape.radius", radius)?;
                pos("shape.half_length", half_length)?;
            }
        }
        finite3(&f("position"), &self.position)?;
        let q = self.orientation;
        let n = q.iter().map(|x| x * x).sum::<f64>().sqrt();
        if !n.is_finite() || n < 1e-6 {
            return Err(err(
                f("orientation"),
                format!("cannot be normalised: {q:?}"),
            ));
        }
        if let Some(p) = &self.path {
            p.validate(k)?;
        }
        Ok(())
    }
}

impl Scene {
    /// Parses YAML text and validates it. `source_name` names the text in errors.
    pub fn from_yaml(text: &str, source_name: &str) -> Result<Scene, SceneError> {
        let scene: Scene = serde_yaml::from_str(text).map_err(|e| SceneError::Parse {
            source_name: source_name.to_string(),
            message: e.to_string(),
        })?;
        scene.validate().map_err(|error| SceneError::Invalid {
            source_name: source_name.to_string(),
            error,
        })?;
        Ok(scene)
    }

    /// A built-in scene by name.
    pub fn builtin(name: &str) -> Option<Scene> {
        BUILTIN_SCENES
            .iter()
            .find(|(n, _)| *n == name)
            .map(|(n, text)| Scene::from_yaml(text, n).expect("built-in scenes are valid"))
    }

    /// The embedded default scene.
    pub fn default_scene() -> Scene {
        Scene::builtin("default").expect("default scene exists")
    }

    /// A built-in scene name, or a path to a YAML file.
    pub fn load(name_or_path: &str) -> Result<Scene, SceneError> {
        if let Some(s) = Scene::builtin(name_or_path) {
            return Ok(s);
        }
        let path = Path::new(name_or_path);
        if !path.exists() {
            let names: Vec<&str> = BUILTIN_SCENES.iter().map(|(n, _)| *n).collect();
            return Err(SceneError::Unknown(
                name_or_path.to_string(),
                names.join(", "),
            ));
        }
        let text = std::fs::read_to_string(path).map_err(|e| SceneError::Io {
            path: name_or_path.to_string(),
            message: e.to_string(),
        })?;
        Scene::from_yaml(&text, name_or_path)
    }

    /// Number of particles per axis of a block.
    pub fn block_counts(&self, b: &Aabb) -> [usize; 3] {
        let dx = self.fluid.spacing;
        let mut n = [0usize; 3];
        for a in 0..3 {
            n[a] = ((b.max[a] - b.min[a]) / dx).round().max(0.0) as usize;
        }
        n
    }

    /// Initial fluid particle positions (block by block, x fastest).
    pub fn fluid_positions(&self) -> Vec<Vector3<f64>> {
        let dx = self.fluid.spacing;
        let mut out = Vec::new();
        for b in &self.fluid.blocks {
            let [nx, ny, nz] = self.block_counts(b);
            for k in 0..nz {
                for j in 0..ny {
                    for i in 0..nx {
                        out.push(Vector3::new(
                            b.min[0] + (i as f64 + 0.5) * dx,
                            b.min[1] + (j as f64 + 0.5) * dx,
                            b.min[2] + (k as f64 + 0.5) * dx,
                        ));
                    }
                }
            }
        }
        out
    }

    /// Number of fluid particles the scene starts with.
    pub fn particle_count(&self) -> usize {
        self.fluid
            .blocks
            .iter()
            .map(|b| self.block_counts(b).iter().product::<usize>())
            .sum()
    }

    /// Checks every field; the first failure names it and says why.
    pub fn validate(&self) -> Result<(), ParamError> {
        let c = &self.container;
        finite3("container.min", &c.min)?;
        finite3("container.max", &c.max)?;
        for a in 0..3 {
            if c.max[a] <= c.min[a] {
                return Err(err(
                    "container",
                    format!("max must exceed min on every axis, got {c:?}"),
                ));
            }
        }
        let dx = self.fluid.spacing;
        if !dx.is_finite() || dx <= 0.0 {
            return Err(err(
                "fluid.spacing",
                format!("must be a finite number > 0, got {dx}"),
            ));
        }
        if self.fluid.blocks.is_empty() {
            return Err(err("fluid.blocks", "at least one block is required"));
        }
        let tol = 1e-9 * (1.0 + c.hi().abs().max());
        for (k, b) in self.fluid.blocks.iter().enumerate() {
            let f = format!("fluid.blocks[{k}]");
            finite3(&format!("{f}.min"), &b.min)?;
            finite3(&format!("{f}.max"), &b.max)?;
            for a in 0..3 {
                if b.max[a] - b.min[a] < dx * 0.5 {
                    return Err(err(
                        &f,
                        format!("must be at least one spacing ({dx} m) wide on every axis"),
                    ));
                }
                if b.min[a] < c.min[a] - tol || b.max[a] > c.max[a] + tol {
                    return Err(err(
                        &f,
                        format!("fluid outside the container: block {b:?}, container {c:?}"),
                    ));
                }
            }
            for (m, o) in self.fluid.blocks.iter().enumerate().take(k) {
                let overlap =
                    (0..3).all(|a| b.min[a] < o.max[a] - tol && o.min[a] < b.max[a] - tol);
                if overlap {
                    return Err(err(&f, format!("overlaps fluid.blocks[{m}]")));
                }
            }
        }
        let n = self.particle_count();
        if n == 0 {
            return Err(err(
                "fluid.blocks",
                "the blocks hold no particle at this spacing",
            ));
        }
        if n > 20_000_000 {
            return Err(err(
                "fluid.blocks",
                format!("{n} particles is more than the 20 million supported"),
            ));
        }
        let cells = (0..3).map(|a| (c.max[a] - c.min[a]) / dx).product::<f64>();
        if cells > 1e9 {
            return Err(err(
                "fluid.spacing",
                "container holds more than 1e9 spacings³: spacing too small",
            ));
        }
        self.solver
            .validate()
            .map_err(|e| err(format!("solver.{}", e.field), e.reason))?;
        finite3("gravity", &self.gravity)?;
        let mut names = std::collections::HashSet::new();
        for (k, t) in self.tools.iter().enumerate() {
            t.validate(k)?;
            if !names.insert(t.name.clone()) {
                return Err(err(
                    format!("tools[{k}].name"),
                    format!("duplicate tool name `{}`", t.name),
                ));
            }
        }
        self.adaptation
            .validate(n)
            .map_err(|e| err(format!("adaptation.{}", e.field), e.reason))?;
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn builtin_scenes_parse_and_validate() {
        for (name, text) in BUILTIN_SCENES {
            let s = Scene::from_yaml(text, name).unwrap_or_else(|e| panic!("{e}"));
            assert!(s.particle_count() > 0);
        }
    }

    /// The fixed benchmark scene of issue 2: 20³ particles at 0.05 m.
    #[test]
    fn dam_break_is_as_specified() {
        let s = Scene::builtin("dam_break").unwrap();
        assert_eq!(s.particle_count(), 8000);
        assert_eq!(s.container.max, [4.0, 1.5, 3.0]);
        assert_eq!(s.fluid.spacing, 0.05);
        assert_eq!(s.solver.h_factor, 2.0);
        assert_eq!(s.solver.dt, 0.001);
        assert_eq!(s.solver.stiffness, 50000.0);
        assert_eq!(s.solver.exponent, 7.0);
        let s27 = Scene::builtin("dam_break_27k").unwrap();
        assert_eq!(s27.particle_count(), 27000);
        assert_eq!(Scene::builtin("paper_box").unwrap().particle_count(), 800);
    }

    fn base() -> String {
        "name: t\ncontainer: {min: [0,0,0], max: [1,1,1]}\nfluid:\n  spacing: 0.1\n  blocks:\n    - {min: [0,0,0], max: [0.5,0.5,0.5]}\n".to_string()
    }

    #[test]
    fn unknown_field_is_named() {
        let e = Scene::from_yaml(&format!("{}spacng: 3\n", base()), "x.yaml").unwrap_err();
        let m = e.to_string();
        assert!(m.contains("unknown field `spacng`"), "{m}");
        let e = Scene::from_yaml(&format!("{}solver: {{stifness: 3}}\n", base()), "x.yaml")
            .unwrap_err();
        assert!(e.to_string().contains("stifness"), "{e}");
    }

    #[test]
    fn negative_spacing_is_rejected() {
        let t = base().replace("spacing: 0.1", "spacing: -0.1");
        let e = Scene::from_yaml(&t, "x.yaml").unwrap_err();
        assert!(e.to_string().contains("fluid.spacing"), "{e}");
    }

    #[test]
    fn fluid_outside_the_box_is_rejected() {
        let t = base().replace("max: [0.5,0.5,0.5]", "max: [0.5,0.5,1.5]");
        let e = Scene::from_yaml(&t, "x.yaml").unwrap_err();
        assert!(e.to_string().contains("fluid outside the container"), "{e}");
    }

    #[test]
    fn bad_solver_value_is_named() {
        let e = Scene::from_yaml(&format!("{}solver: {{dt: 0}}\n", base()), "x.yaml").unwrap_err();
        assert!(e.to_string().contains("solver.dt"), "{e}");
    }

    #[test]
    fn bad_tool_is_named() {
        let t = format!(
            "{}tools:\n  - {{name: a, shape: {{type: sphere, radius: -1}}}}\n",
            base()
        );
        let e = Scene::from_yaml(&t, "x.yaml").unwrap_err();
        assert!(e.to_string().contains("tools[0].shape.radius"), "{e}");
        let t = format!("{}tools:\n  - {{name: a, shape: {{type: sphere, radius: 0.1}}, orientation: [0,0,0,0]}}\n", base());
        let e = Scene::from_yaml(&t, "x.yaml").unwrap_err();
        assert!(e.to_string().contains("orientation"), "{e}");
    }
}
