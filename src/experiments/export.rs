//! Time series of a run for ParaView and Blender (`sph run --out DIR
//! --every N --format vtp|ply`).
//!
//! * `vtp`: one VTK XML PolyData file per frame for the fluid
//!   (`fluid_NNNNNN.vtp`: points with `velocity`, `density`, `pressure`,
//!   `mass` and `id`, one vertex cell each) and one for the tools' surface
//!   samples (`tools_NNNNNN.vtp`, with the tool's index as `tool`), and a
//!   `run.pvd` collection that gives each frame its simulated time, which is
//!   what ParaView opens as one animated source.
//! * `ply`: one binary little-endian PLY file per frame (`fluid_NNNNNN.ply`,
//!   the same per-particle values as doubles, `id` as uint), for Blender and
//!   point-cloud tools; the time is in a comment line of the header.
//!
//! Values are written so that they read back exactly: ASCII doubles in
//! Rust's shortest round-trip form in VTK, raw doubles in PLY. Particles
//! are stored in the solver's order, which changes as they are re-sorted
//! by cell; `id` follows a particle from frame to frame.

use crate::solver::Solver;
use anyhow::{bail, Context};
use std::fmt::Write as _;
use std::path::{Path, PathBuf};

/// The file format of a time series.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum Format {
    /// VTK XML PolyData frames and a `.pvd` collection (ParaView).
    Vtp,
    /// Binary PLY frames (Blender, point-cloud tools).
    Ply,
}

/// Writes a frame every `every` steps (and the initial state) into `dir`.
pub struct Exporter {
    dir: PathBuf,
    format: Format,
    every: u64,
    steps: u64,
    /// (simulated time, fluid file, tools file) of each frame written.
    frames: Vec<(f64, String, Option<String>)>,
}

impl Exporter {
    /// Creates `dir` if needed. `every` is at least 1.
    pub fn new(dir: &Path, format: Format, every: u64) -> anyhow::Result<Exporter> {
        if every == 0 {
            bail!("--every must be at least 1 step");
        }
        std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
        Ok(Exporter {
            dir: dir.to_path_buf(),
            format,
            every,
            steps: 0,
            frames: Vec::new(),
        })
    }

    /// The frames written so far: (simulated time, fluid file name).
    pub fn frames(&self) -> impl Iterator<Item = (f64, &str)> {
        self.frames.iter().map(|(t, f, _)| (*t, f.as_str()))
    }

    /// Writes the state now as the next frame.
    pub fn frame(&mut self, solver: &Solver) -> anyhow::Result<()> {
        let k = self.frames.len();
        let (fluid, tools) = match self.format {
            Format::Vtp => {
                let fluid = format!("fluid_{k:06}.vtp");
                self.write(&fluid, fluid_vtp(solver).as_bytes())?;
                let tools = if solver.tools().is_empty() {
                    None
                } else {
                    let name = format!("tools_{k:06}.vtp");
                    self.write(&name, tools_vtp(solver).as_bytes())?;
                    Some(name)
                };
                (fluid, tools)
            }
            Format::Ply => {
                let fluid = format!("fluid_{k:06}.ply");
                self.write(&fluid, &fluid_ply(solver))?;
                (fluid, None)
            }
        };
        self.frames.push((solver.time(), fluid, tools));
        Ok(())
    }

    /// Counts a step; writes a frame when it is the `every`-th.
    pub fn after_step(&mut self, solver: &Solver) -> anyhow::Result<()> {
        self.steps += 1;
        if self.steps.is_multiple_of(self.every) {
            self.frame(solver)?;
        }
        Ok(())
    }

    /// Writes the `.pvd` collection (VTK) and returns the directory.
    pub fn finish(self) -> anyhow::Result<PathBuf> {
        if self.format == Format::Vtp {
            let mut s = String::from(
                "<?xml version=\"1.0\"?>\n<VTKFile type=\"Collection\" version=\"0.1\">\n  <Collection>\n",
            );
            for (t, fluid, tools) in &self.frames {
                let _ = writeln!(
                    s,
                    "    <DataSet timestep=\"{t}\" part=\"0\" file=\"{fluid}\"/>"
                );
                if let Some(tools) = tools {
                    let _ = writeln!(
                        s,
                        "    <DataSet timestep=\"{t}\" part=\"1\" file=\"{tools}\"/>"
                    );
                }
            }
            s.push_str("  </Collection>\n</VTKFile>\n");
            self.write("run.pvd", s.as_bytes())?;
        }
        Ok(self.dir)
    }

    fn write(&self, name: &str, bytes: &[u8]) -> anyhow::Result<()> {
        let path = self.dir.join(name);
        std::fs::write(&path, bytes).with_context(|| format!("writing {}", path.display()))
    }
}

/// One space-separated ASCII data array of a VTK file.
fn data_array<T: std::fmt::Display>(
    out: &mut String,
    ty: &str,
    name: Option<&str>,
    comps: usize,
    values: impl Iterator<Item = T>,
) {
    let name = name.map(|n| format!(" Name=\"{n}\"")).unwrap_or_default();
    let _ = write!(
        out,
        "        <DataArray type=\"{ty}\"{name} NumberOfComponents=\"{comps}\" format=\"ascii\">"
    );
    for (i, v) in values.enumerate() {
        if i > 0 {
            out.push(' ');
        }
        let _ = write!(out, "{v}");
    }
    out.push_str("</DataArray>\n");
}

/// A PolyData file of points, one vertex cell each, with `point_data`
/// written by the caller between the `PointData` tags.
fn polydata(points: &[[f64; 3]], point_data: impl FnOnce(&mut String)) -> String {
    let n = points.len();
    let mut s = format!(
        "<?xml version=\"1.0\"?>\n<VTKFile type=\"PolyData\" version=\"1.0\" byte_order=\"LittleEndian\" header_type=\"UInt64\">\n  <PolyData>\n    <Piece NumberOfPoints=\"{n}\" NumberOfVerts=\"{n}\" NumberOfLines=\"0\" NumberOfStrips=\"0\" NumberOfPolys=\"0\">\n      <PointData>\n"
    );
    point_data(&mut s);
    s.push_str("      </PointData>\n      <Points>\n");
    data_array(&mut s, "Float64", None, 3, points.iter().flatten());
    s.push_str("      </Points>\n      <Verts>\n");
    data_array(&mut s, "Int64", Some("connectivity"), 1, 0..n);
    data_array(&mut s, "Int64", Some("offsets"), 1, 1..=n);
    s.push_str("      </Verts>\n    </Piece>\n  </PolyData>\n</VTKFile>\n");
    s
}

fn fluid_vtp(solver: &Solver) -> String {
    let f = solver.fluid();
    let points: Vec<[f64; 3]> = f.pos.iter().map(|p| [p.x, p.y, p.z]).collect();
    polydata(&points, |s| {
        let vel = f.vel.iter().flat_map(|v| [v.x, v.y, v.z]);
        data_array(s, "Float64", Some("velocity"), 3, vel);
        data_array(s, "Float64", Some("density"), 1, f.density.iter());
        data_array(s, "Float64", Some("pressure"), 1, f.pressure.iter());
        data_array(s, "Float64", Some("mass"), 1, f.mass.iter());
        data_array(s, "UInt32", Some("id"), 1, f.id.iter());
    })
}

fn tools_vtp(solver: &Solver) -> String {
    let mut points = Vec::new();
    let mut tool = Vec::new();
    for (k, t) in solver.tools().iter().enumerate() {
        for p in &t.layer.points {
            let w = t.pose * nalgebra::Point3::from(*p);
            points.push([w.x, w.y, w.z]);
            tool.push(k as u32);
        }
    }
    polydata(&points, |s| {
        data_array(s, "UInt32", Some("tool"), 1, tool.iter());
    })
}

fn fluid_ply(solver: &Solver) -> Vec<u8> {
    let f = solver.fluid();
    let mut out = Vec::with_capacity(256 + f.len() * 76);
    let header = format!(
        "ply\nformat binary_little_endian 1.0\ncomment adaptive_sph t = {} s\nelement vertex {}\n\
         property double x\nproperty double y\nproperty double z\n\
         property double vx\nproperty double vy\nproperty double vz\n\
         property double density\nproperty double pressure\nproperty double mass\n\
         property uint id\nend_header\n",
        solver.time(),
        f.len()
    );
    out.extend_from_slice(header.as_bytes());
    for i in 0..f.len() {
        let (p, v) = (f.pos[i], f.vel[i]);
        for x in [
            p.x,
            p.y,
            p.z,
            v.x,
            v.y,
            v.z,
            f.density[i],
            f.pressure[i],
            f.mass[i],
        ] {
            out.extend_from_slice(&x.to_le_bytes());
        }
        out.extend_from_slice(&f.id[i].to_le_bytes());
    }
    out
}
