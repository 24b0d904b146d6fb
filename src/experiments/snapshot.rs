//! SVG drawings of the particles (side and top views, coloured by speed),
//! so a user without RViz sees the fluid.

use crate::solver::Solver;
use plotters::prelude::*;
use std::path::Path;

fn colour(t: f64) -> RGBColor {
    // Blue (slow) → cyan → yellow → red (fast).
    let t = t.clamp(0.0, 1.0);
    let (r, g, b) = if t < 0.33 {
        let u = t / 0.33;
        (0.0, u, 1.0)
    } else if t < 0.66 {
        let u = (t - 0.33) / 0.33;
        (u, 1.0, 1.0 - u)
    } else {
        let u = (t - 0.66) / 0.34;
        (1.0, 1.0 - u, 0.0)
    };
    RGBColor((r * 255.0) as u8, (g * 255.0) as u8, (b * 255.0) as u8)
}

/// Writes an SVG with a side view (x–z) and a top view (x–y) of the fluid,
/// tools drawn as grey boundary particles.
pub fn write_svg(solver: &Solver, path: &Path, title: &str) -> anyhow::Result<()> {
    let (lo, hi) = solver.container();
    let ext = hi - lo;
    let width = 1000u32;
    let side_h = ((width as f64 - 80.0) * ext.z / ext.x + 80.0).clamp(200.0, 900.0) as u32;
    let top_h = ((width as f64 - 80.0) * ext.y / ext.x + 80.0).clamp(150.0, 900.0) as u32;
    let root = SVGBackend::new(path, (width, side_h + top_h + 40)).into_drawing_area();
    root.fill(&WHITE)?;
    let root = root.titled(title, ("sans-serif", 20))?;
    let (side, top) = root.split_vertically(side_h);
    let f = solver.fluid();
    let vmax = f.vel.iter().map(|v| v.norm()).fold(1e-9, f64::max);
    let nw = solver.wall_particle_count();
    let tools = &solver.boundary_positions()[nw..];
    for (area, ay, label) in [(&side, 2usize, "z [m]"), (&top, 1usize, "y [m]")] {
        let mut chart = ChartBuilder::on(area)
            .margin(10)
            .x_label_area_size(30)
            .y_label_area_size(50)
            .build_cartesian_2d(lo.x..hi.x, lo[ay]..hi[ay])?;
        chart
            .configure_mesh()
            .x_desc("x [m]")
            .y_desc(label)
            .disable_mesh()
            .draw()?;
        chart.draw_series(
            tools
                .iter()
                .map(|p| Circle::new((p.x, p[ay]), 2, RGBColor(120, 120, 120).filled())),
        )?;
        chart.draw_series(
            f.pos
                .iter()
                .zip(&f.vel)
                .map(|(p, v)| Circle::new((p.x, p[ay]), 2, colour(v.norm() / vmax).filled())),
        )?;
    }
    root.present()?;
    Ok(())
}
