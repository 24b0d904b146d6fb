//! What the examples share.

use adaptive_sph::experiments::forces::SubmergedCase;
use adaptive_sph::params::ToolVolumes;
use adaptive_sph::scene::ToolShape;

fn volumes(s: &str) -> Result<ToolVolumes, String> {
    match s {
        "area" => Ok(ToolVolumes::Area),
        "akinci" => Ok(ToolVolumes::Akinci),
        _ => Err(format!("{s:?}: area or akinci")),
    }
}

fn shake(s: &str) -> Result<[f64; 4], String> {
    let v: Vec<f64> = s
        .split(',')
        .map(|x| x.trim().parse::<f64>().map_err(|e| format!("{x:?}: {e}")))
        .collect::<Result<_, _>>()?;
    match v[..] {
        [a, period, start, duration]
            if v.iter().all(|x| x.is_finite())
                && period > 0.0
                && start >= 0.0
                && duration > 0.0 =>
        {
            Ok([a, period, start, duration])
        }
        _ => Err(format!(
            "{s:?}: amplitude,period,start,duration (period and duration > 0, start >= 0)"
        )),
    }
}

/// The arguments of the still-tool examples (`buoyancy`, `floating`),
/// flattened into each one's own (`#[command(flatten)]`).
#[derive(clap::Args)]
pub struct CaseArgs {
    /// Particle spacings [m], comma-separated.
    #[arg(long = "dx", value_delimiter = ',', default_value = "0.03,0.02")]
    pub dxs: Vec<f64>,
    /// Tools, comma-separated: sphere, box, box_tilted, cylinder,
    /// cylinder_lying, capsule, small_sphere.
    #[arg(
        long = "shape",
        value_delimiter = ',',
        default_value = "sphere,box,cylinder,capsule",
        value_parser = shape
    )]
    pub shapes: Vec<NamedShape>,
    /// Settling time [s].
    #[arg(long, default_value_t = 2.0)]
    pub settle: f64,
    /// Averaging time [s].
    #[arg(long, default_value_t = 1.0)]
    pub average: f64,
    /// `solver.tool_inset` [spacings].
    #[arg(long, default_value_t = 0.25)]
    pub inset: f64,
    /// Width of the square container [m] (the cases' own if unset: 0.4,
    /// `floating` 0.6).
    #[arg(long)]
    pub width: Option<f64>,
    /// The stiffness β times this.
    #[arg(long, default_value_t = 1.0)]
    pub stiffness_factor: f64,
    /// `solver.tool_volumes`: area or akinci.
    #[arg(long, default_value = "area", value_parser = volumes)]
    pub volumes: ToolVolumes,
    /// β × (1 + J·1e-12): the same case with other bits, for the spread of
    /// a reading under round-off.
    #[arg(long, default_value_t = 0, allow_hyphen_values = true)]
    pub perturb: i32,
    /// While settling, move the tool up and down: amplitude [spacings],
    /// period [s], start [s], duration [s] (then still where it was).
    #[arg(long, value_parser = shake)]
    pub shake: Option<[f64; 4]>,
}

impl CaseArgs {
    /// The case's settling and averaging times and tool inset, from the
    /// arguments.
    pub fn apply(&self, case: &mut SubmergedCase) {
        case.settle = self.settle;
        case.average = self.average;
        case.tool_inset = self.inset;
        case.tool_volumes = self.volumes;
        case.stiffness_factor = self.stiffness_factor;
        if let Some(w) = self.width {
            case.width = w;
        }
        case.perturb = self.perturb;
        case.shake = self.shake;
    }
}

/// A test tool named on the command line.
#[derive(Clone)]
pub struct NamedShape {
    pub name: String,
    pub shape: ToolShape,
    /// Quaternion [x, y, z, w].
    pub orientation: [f64; 4],
}

/// The examples' test tools by name: the shape (half-size 0.06 m, 2
/// spacings at dx 0.03 m; `small_sphere` 0.03 m) and its orientation
/// (`box_tilted` and `cylinder_lying` turned, the rest upright); an
/// unknown name is refused with the list of known ones. `NAME*k` scales
/// the shape's sizes by k (`sphere*1.5`: radius 0.09 m).
pub fn shape(name: &str) -> Result<NamedShape, String> {
    if let Some((base, k)) = name.split_once('*') {
        let k: f64 = k.parse().map_err(|e| format!("{name:?}: {e}"))?;
        if !(k.is_finite() && k > 0.0) {
            return Err(format!("{name:?}: the scale must be positive"));
        }
        let mut s = shape(base)?;
        s.name = name.to_string();
        s.shape = match s.shape {
            ToolShape::Sphere { radius } => ToolShape::Sphere { radius: k * radius },
            ToolShape::Box { half_extents } => ToolShape::Box {
                half_extents: half_extents.map(|x| k * x),
            },
            ToolShape::Cylinder {
                radius,
                half_length,
            } => ToolShape::Cylinder {
                radius: k * radius,
                half_length: k * half_length,
            },
            ToolShape::Capsule {
                radius,
                half_length,
            } => ToolShape::Capsule {
                radius: k * radius,
                half_length: k * half_length,
            },
        };
        return Ok(s);
    }
    let id = [0.0, 0.0, 0.0, 1.0];
    // A quarter turn about x: the axis of a cylinder or capsule horizontal.
    let (s, c) = (
        std::f64::consts::FRAC_PI_4.sin(),
        std::f64::consts::FRAC_PI_4.cos(),
    );
    let about_x = [s, 0.0, 0.0, c];
    // 30° about (1, 1, 0)/√2: a box with no face aligned with the lattice.
    let (s6, c6) = (
        (std::f64::consts::PI / 12.0).sin() / 2f64.sqrt(),
        (std::f64::consts::PI / 12.0).cos(),
    );
    let tilted = [s6, s6, 0.0, c6];
    let (shape, orientation) = match name {
        "sphere" => (ToolShape::Sphere { radius: 0.06 }, id),
        "box" => (
            ToolShape::Box {
                half_extents: [0.06, 0.06, 0.06],
            },
            id,
        ),
        "box_tilted" => (
            ToolShape::Box {
                half_extents: [0.06, 0.06, 0.06],
            },
            tilted,
        ),
        "cylinder" => (
            ToolShape::Cylinder {
                radius: 0.06,
                half_length: 0.08,
            },
            id,
        ),
        "cylinder_lying" => (
            ToolShape::Cylinder {
                radius: 0.06,
                half_length: 0.08,
            },
            about_x,
        ),
        "capsule" => (
            ToolShape::Capsule {
                radius: 0.06,
                half_length: 0.04,
            },
            id,
        ),
        "small_sphere" => (ToolShape::Sphere { radius: 0.03 }, id),
        other => {
            return Err(format!(
                "unknown tool `{other}` (sphere, box, box_tilted, cylinder, cylinder_lying, capsule, small_sphere)"
            ))
        }
    };
    Ok(NamedShape {
        name: name.to_string(),
        shape,
        orientation,
    })
}
