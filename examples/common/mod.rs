//! What the examples share.

use adaptive_sph::scene::ToolShape;

/// The examples' test tools by name: the shape (half-size 0.06 m, 2
/// spacings at dx 0.03 m; `small_sphere` 0.03 m) and its orientation,
/// quaternion [x, y, z, w] (`box_tilted` and `cylinder_lying` turned,
/// the rest upright).
pub fn shape(name: &str) -> (ToolShape, [f64; 4]) {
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
    match name {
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
        other => panic!("unknown shape `{other}`"),
    }
}
