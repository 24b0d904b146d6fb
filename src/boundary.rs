//! Boundary particles after Akinci et al. 2012 ("Versatile rigid-fluid
//! coupling for incompressible SPH"): walls and tools are sampled into a
//! single layer of particles; each carries a volume V_b = 1/Σ_k w_bk over
//! the particles of its own object, and acts on fluid with the pseudo-mass
//! Ψ_b = ρ0·V_b, in the density sum and (pressure mirrored: P_b = P_i,
//! ρ_b = ρ_i) in the pressure force.

use crate::grid::CellGrid;
use crate::kernel;
use crate::scene::ToolShape;
use nalgebra::Vector3;
use rayon::prelude::*;
use std::f64::consts::PI;

/// Surface of the box [lo − dx/2, hi + dx/2] sampled at about `dx`: the wall
/// layer sits half a spacing outside the container faces, so the first
/// fluid layer (at dx/2 inside) is one spacing from it.
pub fn sample_container(lo: Vector3<f64>, hi: Vector3<f64>, dx: f64) -> Vec<Vector3<f64>> {
    let a = lo - Vector3::repeat(dx / 2.0);
    let b = hi + Vector3::repeat(dx / 2.0);
    sample_box_surface(a, b, dx)
}

/// Points on the surface of the box [a, b], spacing at most `dx` per axis.
pub fn sample_box_surface(a: Vector3<f64>, b: Vector3<f64>, dx: f64) -> Vec<Vector3<f64>> {
    box_layer(a, b, dx).points
}

/// Most area classes a sampled shape has (a box: faces, edges and corners
/// by the axes they are normal to, 7).
pub const MAX_AREA_CLASSES: usize = 8;

/// A boundary layer: sample points and the surface area each stands for,
/// by class (a shape's samples fall into a few classes of equal area).
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Layer {
    /// Sample points (a tool's frame).
    pub points: Vec<Vector3<f64>>,
    /// Area class of each point: an index into `areas`.
    pub class: Vec<u8>,
    /// Surface area per sample of each class [m²].
    pub areas: Vec<f64>,
}

impl Layer {
    /// Appends points of one new class with `area` per point.
    fn push_class(&mut self, points: impl IntoIterator<Item = Vector3<f64>>, area: f64) {
        let c = self.areas.len() as u8;
        let before = self.points.len();
        self.points.extend(points);
        if self.points.len() > before {
            self.class.resize(self.points.len(), c);
            self.areas.push(area);
        }
    }
}

/// `sample_box_surface` with areas: a face normal to axis k is a lattice
/// of the other two axes' steps, so its samples stand for their product;
/// a sample on an edge or a corner for the mean of its faces' (classes by
/// the set of faces a point lies on).
fn box_layer(a: Vector3<f64>, b: Vector3<f64>, dx: f64) -> Layer {
    let ext = b - a;
    let n = [0, 1, 2].map(|k| ((ext[k] / dx).round() as usize).max(1));
    let step = Vector3::new(
        ext.x / n[0] as f64,
        ext.y / n[1] as f64,
        ext.z / n[2] as f64,
    );
    let face = [step.y * step.z, step.x * step.z, step.x * step.y];
    // class of each set of faces (bit k: on a face normal to axis k)
    let mut class_of = [u8::MAX; 8];
    let mut layer = Layer::default();
    for k in 0..=n[2] {
        for j in 0..=n[1] {
            for i in 0..=n[0] {
                let on = [
                    i == 0 || i == n[0],
                    j == 0 || j == n[1],
                    k == 0 || k == n[2],
                ];
                let mask = (0..3).filter(|&ax| on[ax]).fold(0, |m, ax| m | 1 << ax);
                if mask == 0 {
                    continue;
                }
                if class_of[mask] == u8::MAX {
                    // the mean of the faces' areas the point lies on
                    let (sum, count) = (0..3)
                        .filter(|&ax| on[ax])
                        .fold((0.0, 0.0), |(s, c), ax| (s + face[ax], c + 1.0));
                    class_of[mask] = layer.areas.len() as u8;
                    layer.areas.push(sum / count);
                }
                layer.points.push(
                    a + Vector3::new(i as f64 * step.x, j as f64 * step.y, k as f64 * step.z),
                );
                layer.class.push(class_of[mask]);
            }
        }
    }
    layer
}

/// How much more fluid per unit area a flat layer with `area` per sample
/// stands in for than one sampled on the square lattice of spacing `dx`,
/// both weighed by Akinci's volumes at kernel radius `h`: Akinci's
/// V_b = 1/Σ_k w_bk per area, 1/(a·Σ_lattice w), falls as the layer gets
/// sparser (the sample's own w(0) weighs more), by about 27 % from 0.8 to
/// 1.3 spacings at h = 2 dx. Multiplying V_b by this gain makes a layer's
/// Ψ per area that of the lattice at `dx` whatever its own density (the
/// square lattice at the same area stands for any pattern: a hexagonal one
/// differs by under 0.5 %).
pub fn area_gain(area: f64, dx: f64, h: f64) -> f64 {
    area * kernel::plane_lattice_sum(area.sqrt(), h) / (dx * dx * kernel::plane_lattice_sum(dx, h))
}

/// Fibonacci points on a sphere (or, with `upper`/`lower`, a hemisphere
/// shifted by `offset_z`), about one per dx²; returns the area per point.
fn fibonacci_sphere(
    r: f64,
    dx: f64,
    hemi: Option<bool>,
    offset_z: f64,
    out: &mut Vec<Vector3<f64>>,
) -> f64 {
    let full = ((4.0 * PI * r * r) / (dx * dx)).ceil().max(12.0) as usize;
    let golden = PI * (3.0 - 5f64.sqrt());
    for k in 0..full {
        let z = 1.0 - 2.0 * (k as f64 + 0.5) / full as f64;
        let rho = (1.0 - z * z).max(0.0).sqrt();
        let th = golden * k as f64;
        let p = Vector3::new(r * rho * th.cos(), r * rho * th.sin(), r * z);
        match hemi {
            Some(true) if p.z < 0.0 => continue,
            Some(false) if p.z > 0.0 => continue,
            _ => {}
        }
        out.push(p + Vector3::new(0.0, 0.0, offset_z));
    }
    4.0 * PI * r * r / full as f64
}

/// A ring of radius r at height z, at most dx apart; returns their arc
/// spacing.
fn rings(r: f64, dx: f64, z: f64, out: &mut Vec<Vector3<f64>>) -> f64 {
    let n = ((2.0 * PI * r) / dx).ceil().max(6.0) as usize;
    for k in 0..n {
        let th = 2.0 * PI * k as f64 / n as f64;
        out.push(Vector3::new(r * th.cos(), r * th.sin(), z));
    }
    2.0 * PI * r / n as f64
}

/// A disk of radius r at height z in rings; returns the area per point.
fn disk(r: f64, dx: f64, z: f64, out: &mut Vec<Vector3<f64>>) -> f64 {
    let first = out.len();
    out.push(Vector3::new(0.0, 0.0, z));
    let nr = (r / dx).round().max(1.0) as usize;
    for k in 1..=nr {
        rings(r * k as f64 / nr as f64, dx, z, out);
    }
    PI * r * r / (out.len() - first) as f64
}

/// The shape moved inward by `inset` on every face (each half-size shrunk
/// by at most half of itself, so a thin shape keeps a finite core).
pub fn inset_shape(shape: &ToolShape, inset: f64) -> ToolShape {
    let shrink = |s: f64| s - inset.min(0.5 * s);
    match *shape {
        ToolShape::Sphere { radius } => ToolShape::Sphere {
            radius: shrink(radius),
        },
        ToolShape::Box { half_extents } => ToolShape::Box {
            half_extents: half_extents.map(shrink),
        },
        ToolShape::Cylinder {
            radius,
            half_length,
        } => ToolShape::Cylinder {
            radius: shrink(radius),
            half_length: shrink(half_length),
        },
        ToolShape::Capsule {
            radius,
            half_length,
        } => ToolShape::Capsule {
            radius: shrink(radius),
            half_length,
        },
    }
}

/// A tool's boundary layer in its own frame, at about spacing `dx`: the
/// surface of the shape inset by `inset` [m] (`inset_shape`).
pub fn sample_tool(shape: &ToolShape, dx: f64, inset: f64) -> Layer {
    sample_surface(&inset_shape(shape, inset), dx)
}

/// How far outside a tool's surface fluid is not seeded or inserted [m]:
/// half a spacing beyond its boundary layer (`inset` below the surface),
/// as the first fluid layer starts half a spacing inside the container's
/// faces, whose layer is half a spacing outside them.
pub fn tool_seed_margin(dx: f64, inset: f64) -> f64 {
    0.5 * dx - inset
}

/// A shape's surface in its own frame, at about spacing `dx`, with the
/// area each sample stands for.
pub fn sample_surface(shape: &ToolShape, dx: f64) -> Layer {
    let mut layer = Layer::default();
    let mut pts = Vec::new();
    match *shape {
        ToolShape::Sphere { radius } => {
            let a = fibonacci_sphere(radius, dx, None, 0.0, &mut pts);
            layer.push_class(pts, a);
        }
        ToolShape::Box { half_extents } => {
            let h = Vector3::from(half_extents);
            layer = box_layer(-h, h, dx);
        }
        ToolShape::Cylinder {
            radius,
            half_length,
        } => {
            let nz = ((2.0 * half_length) / dx).round().max(1.0) as usize;
            let mut arc = 0.0;
            for k in 1..nz {
                arc = rings(
                    radius,
                    dx,
                    -half_length + 2.0 * half_length * k as f64 / nz as f64,
                    &mut pts,
                );
            }
            layer.push_class(pts.drain(..), arc * 2.0 * half_length / nz as f64);
            let a = disk(radius, dx, -half_length, &mut pts);
            disk(radius, dx, half_length, &mut pts);
            layer.push_class(pts, a);
        }
        ToolShape::Capsule {
            radius,
            half_length,
        } => {
            let nz = ((2.0 * half_length) / dx).round().max(1.0) as usize;
            let mut arc = 0.0;
            for k in 0..=nz {
                arc = rings(
                    radius,
                    dx,
                    -half_length + 2.0 * half_length * k as f64 / nz as f64,
                    &mut pts,
                );
            }
            layer.push_class(pts.drain(..), arc * 2.0 * half_length / nz as f64);
            let a = fibonacci_sphere(radius, dx, Some(true), half_length, &mut pts);
            fibonacci_sphere(radius, dx, Some(false), -half_length, &mut pts);
            layer.push_class(pts, a);
        }
    }
    layer
}

/// Whether a point (tool frame) lies inside the tool, grown by `margin`.
pub fn tool_contains(shape: &ToolShape, p: &Vector3<f64>, margin: f64) -> bool {
    match *shape {
        ToolShape::Sphere { radius } => p.norm() < radius + margin,
        ToolShape::Box { half_extents } => (0..3).all(|a| p[a].abs() < half_extents[a] + margin),
        ToolShape::Cylinder {
            radius,
            half_length,
        } => p.z.abs() < half_length + margin && (p.x * p.x + p.y * p.y).sqrt() < radius + margin,
        ToolShape::Capsule {
            radius,
            half_length,
        } => {
            let z = p.z.clamp(-half_length, half_length);
            (p - Vector3::new(0.0, 0.0, z)).norm() < radius + margin
        }
    }
}

/// For a point (tool frame) inside `shape`: the nearest point of its
/// surface and the outward normal there; `None` outside. A point at a
/// shape's centre, with no nearest direction, leaves along +z.
pub fn surface_exit(shape: &ToolShape, p: &Vector3<f64>) -> Option<(Vector3<f64>, Vector3<f64>)> {
    if !tool_contains(shape, p, 0.0) {
        return None;
    }
    let up = Vector3::z();
    let radial = |d: Vector3<f64>| {
        let r = d.norm();
        if r > 0.0 {
            d / r
        } else {
            up
        }
    };
    Some(match *shape {
        ToolShape::Sphere { radius } => {
            let n = radial(*p);
            (n * radius, n)
        }
        ToolShape::Box { half_extents: e } => {
            // out through the nearest face
            let k = (0..3)
                .min_by(|&a, &b| (e[a] - p[a].abs()).total_cmp(&(e[b] - p[b].abs())))
                .unwrap_or(2);
            let mut n = Vector3::zeros();
            n[k] = if p[k] < 0.0 { -1.0 } else { 1.0 };
            let mut q = *p;
            q[k] = n[k] * e[k];
            (q, n)
        }
        ToolShape::Cylinder {
            radius,
            half_length,
        } => {
            let rho = (p.x * p.x + p.y * p.y).sqrt();
            if radius - rho < half_length - p.z.abs() {
                let n = radial(Vector3::new(p.x, p.y, 0.0));
                (Vector3::new(n.x * radius, n.y * radius, p.z), n)
            } else {
                let s = if p.z < 0.0 { -1.0 } else { 1.0 };
                (Vector3::new(p.x, p.y, s * half_length), up * s)
            }
        }
        ToolShape::Capsule {
            radius,
            half_length,
        } => {
            let c = Vector3::new(0.0, 0.0, p.z.clamp(-half_length, half_length));
            let n = radial(p - c);
            (c + n * radius, n)
        }
    })
}

/// `x` (finite, ≥ 0) rounded to the nearest value with 40 bits of mantissa.
fn round_mantissa(x: f64) -> f64 {
    const DROP: u32 = 52 - 40;
    let b = x.to_bits();
    let half = 1u64 << (DROP - 1);
    f64::from_bits((b + half) & !((1u64 << DROP) - 1))
}

/// A grid of cell size `cell` over the bounding box of `points` (not
/// empty), holding them.
fn grid_over(points: &[Vector3<f64>], cell: f64) -> CellGrid {
    let mut g = CellGrid::default();
    fill_grid_over(&mut g, points, cell);
    g
}

/// `grid_over` into `g`, keeping its allocations.
fn fill_grid_over(g: &mut CellGrid, points: &[Vector3<f64>], cell: f64) {
    let (mut lo, mut hi) = (points[0], points[0]);
    for p in points {
        lo = lo.inf(p);
        hi = hi.sup(p);
    }
    g.reshape(lo, hi, cell);
    g.build(points);
}

/// Akinci volumes V_b = 1 / Σ_k w(|x_b − x_k|, h) over the given points (one
/// object), k including b itself.
pub fn akinci_volumes(points: &[Vector3<f64>], h: f64, out: &mut Vec<f64>) {
    akinci_volumes_in(&mut CellGrid::default(), points, h, out);
}

/// `akinci_volumes` with `grid` as scratch: a caller that keeps it
/// allocates nothing once the grid is large enough (the tools' volumes at
/// every step of a transition). The same bits as `akinci_volumes`.
pub fn akinci_volumes_in(grid: &mut CellGrid, points: &[Vector3<f64>], h: f64, out: &mut Vec<f64>) {
    out.clear();
    if points.is_empty() {
        return;
    }
    fill_grid_over(grid, points, h);
    let g = &*grid;
    // In parallel (on the caller's rayon pool); each sum is serial, so the
    // result does not depend on the thread count.
    out.par_extend(points.par_iter().map(|p| {
        let mut s = 0.0;
        g.for_each_candidate(p, |k| s += kernel::w((points[k as usize] - p).norm(), h));
        1.0 / s
    }));
}

/// Akinci volumes of a point set that never moves (the container walls) for
/// a kernel radius that changes at every step of a count transition.
///
/// Once (and again when h outgrows the reach, or falls below
/// 1/[`StaticVolumes::SHRINK`] of it) the distances from every point to the
/// points closer than a reach ≥ h are found with a grid and sorted. Points
/// with the same sorted distances (to the bit) form a class: on a wall
/// lattice almost every point of a face's interior shares one class, and
/// the rest sit in a few per edge and corner. A new h then costs one kernel
/// sum per class, with no grid and no candidate outside the reach (a grid
/// query at cell size h visits about ten candidates for each one inside the
/// support of a flat layer), and the memory is one class index per point.
#[derive(Debug, Clone, Default)]
pub struct StaticVolumes {
    /// Distance the classes were collected for (0: none) [m].
    reach: f64,
    /// Class of each point.
    class: Vec<u32>,
    /// Distances of class c: `dist[start[c]..start[c + 1]]`, ascending.
    start: Vec<u32>,
    /// |x_b − x_k| within the reach, b's own 0 included [m].
    dist: Vec<f64>,
    /// Volume of each class at the last h (scratch).
    vol: Vec<f64>,
}

impl StaticVolumes {
    /// Reach collected for a kernel radius h [-].
    pub const GROW: f64 = 1.25;
    /// A reach above this many h is collected again (fewer dead pairs) [-].
    pub const SHRINK: f64 = 1.6;

    /// V_b = 1 / Σ_k w(|x_b − x_k|, h) for the points, as
    /// [`akinci_volumes`] computes them up to the order of the sum. The
    /// points must be the same as at the previous call (or the cache is
    /// empty): their number is checked, not their positions.
    pub fn volumes(&mut self, points: &[Vector3<f64>], h: f64, out: &mut Vec<f64>) {
        let stale =
            self.class.len() != points.len() || h > self.reach || h * Self::SHRINK < self.reach;
        if stale {
            self.collect(points, h * Self::GROW);
        }
        let (start, dist) = (&self.start, &self.dist);
        // kernel::w with 1/h hoisted out of the loop (a product per pair
        // instead of a quotient; the value differs from kernel::w by an ulp)
        let (inv_h, c) = (1.0 / h, kernel::w(0.0, h));
        let w = move |r: f64| {
            let q = (1.0 - r * inv_h).max(0.0);
            c * q * q * q
        };
        self.vol.clear();
        self.vol
            .par_extend((0..start.len().saturating_sub(1)).into_par_iter().map(|k| {
                let d = &dist[start[k] as usize..start[k + 1] as usize];
                // Four partial sums in a fixed order: the adds are
                // independent, so they pipeline, and the result does not
                // depend on threads.
                let mut acc = [0.0f64; 4];
                let mut quads = d.chunks_exact(4);
                for q in &mut quads {
                    for (a, &r) in acc.iter_mut().zip(q) {
                        *a += w(r);
                    }
                }
                for (a, &r) in acc.iter_mut().zip(quads.remainder()) {
                    *a += w(r);
                }
                1.0 / ((acc[0] + acc[1]) + (acc[2] + acc[3]))
            }));
        let vol = &self.vol;
        out.clear();
        out.par_extend(self.class.par_iter().map(|&k| vol[k as usize]));
    }

    fn collect(&mut self, points: &[Vector3<f64>], reach: f64) {
        self.class.clear();
        self.start.clear();
        self.dist.clear();
        self.start.push(0);
        self.reach = reach;
        if points.is_empty() {
            return;
        }
        let g = grid_over(points, reach);
        // One point at a time into one buffer, and classes into flat arrays
        // found through a map from a hash of the sorted distances: no small
        // allocation per point or per class, which a node that collects at
        // every transition would leave behind as heap fragments (a 10-minute
        // soak's RSS grew 7 % with a Vec per point).
        let mut buf: Vec<f64> = Vec::new();
        let mut by_hash: std::collections::HashMap<u64, u32> = Default::default();
        // classes sharing a hash, chained: next[c] = the next class or MAX
        let mut next: Vec<u32> = Vec::new();
        for p in points {
            buf.clear();
            g.for_each_candidate(p, |k| {
                let r = (points[k as usize] - p).norm();
                if r < reach {
                    buf.push(r);
                }
            });
            // Each distance rounded to 40 bits of mantissa (relative 2^-41,
            // 5e-13): equal lattice distances that differ only in their last
            // bits (positions a + k·step round differently) then fall in one
            // class; unrounded, a box's walls at a large h had a class for
            // most points (+1.7 MB while a transition ran at 500 particles in
            // the default scene). Non-negative f64s order as their bits do.
            for r in buf.iter_mut() {
                *r = round_mantissa(*r);
            }
            buf.sort_unstable_by_key(|r| r.to_bits());
            let mut hasher = std::collections::hash_map::DefaultHasher::new();
            for r in &buf {
                std::hash::Hash::hash(&r.to_bits(), &mut hasher);
            }
            let key = std::hash::Hasher::finish(&hasher);
            let (start, dist) = (&self.start, &self.dist);
            let same = |c: u32| {
                let d = &dist[start[c as usize] as usize..start[c as usize + 1] as usize];
                d.len() == buf.len() && d.iter().zip(&buf).all(|(a, b)| a.to_bits() == b.to_bits())
            };
            let mut found = None;
            let mut c = by_hash.get(&key).copied().unwrap_or(u32::MAX);
            while c != u32::MAX {
                if same(c) {
                    found = Some(c);
                    break;
                }
                c = next[c as usize];
            }
            let k = match found {
                Some(c) => c,
                None => {
                    let c = next.len() as u32;
                    next.push(by_hash.insert(key, c).unwrap_or(u32::MAX));
                    self.dist.extend_from_slice(&buf);
                    self.start.push(self.dist.len() as u32);
                    c
                }
            };
            self.class.push(k);
        }
        self.class.shrink_to_fit();
        self.dist.shrink_to_fit();
    }

    /// Number of classes (distinct neighbourhoods) collected.
    pub fn classes(&self) -> usize {
        self.start.len().saturating_sub(1)
    }

    /// Frees the classes.
    pub fn clear(&mut self) {
        *self = StaticVolumes::default();
    }

    /// Heap memory held [bytes].
    pub fn heap_bytes(&self) -> usize {
        4 * (self.class.capacity() + self.start.capacity())
            + 8 * (self.dist.capacity() + self.vol.capacity())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn container_layer_has_no_duplicates() {
        let pts = sample_container(Vector3::zeros(), Vector3::new(1.0, 0.5, 0.5), 0.1);
        for (i, p) in pts.iter().enumerate() {
            for q in &pts[i + 1..] {
                assert!((p - q).norm() > 0.05);
            }
        }
        // 12 × 7 × 7 lattice, surface only: 12·7·7 − 10·5·5.
        assert_eq!(pts.len(), 12 * 7 * 7 - 10 * 5 * 5);
    }

    /// For a flat layer the volume is 1/(in-plane lattice sum).
    #[test]
    fn volume_of_flat_wall_interior() {
        let dx = 0.05;
        let h = 0.1;
        let pts = sample_box_surface(Vector3::zeros(), Vector3::new(2.0, 2.0, 2.0), dx);
        let mut v = Vec::new();
        akinci_volumes(&pts, h, &mut v);
        let centre = pts
            .iter()
            .position(|p| (p - Vector3::new(1.0, 1.0, 0.0)).norm() < 1e-9)
            .unwrap();
        let expect = 1.0 / kernel::plane_lattice_sum(dx, h);
        assert!((v[centre] - expect).abs() < 1e-12 * expect);
    }

    /// The cached volumes equal the grid's at every h of a 800 → 100 style
    /// growth and back (h × 2 then ÷ 2, through re-collections). Tolerance:
    /// the classes' distances are rounded to 40 bits of mantissa (5e-13
    /// relative), which moves a term w by 3r/(h − r) times that; a sum of
    /// positive terms moves by at most the largest such factor over its
    /// terms that are not negligible, well under 1e-10.
    #[test]
    fn static_volumes_match_a_fresh_grid_sum_as_h_changes() {
        let dx = 0.05;
        let pts = sample_container(Vector3::zeros(), Vector3::new(0.5, 0.4, 0.3), dx);
        let mut cache = StaticVolumes::default();
        let (mut a, mut b) = (Vec::new(), Vec::new());
        let hs: Vec<f64> = (0..=40)
            .map(|k| 0.1 * 2f64.powf(k as f64 / 20.0))
            .chain((0..=40).rev().map(|k| 0.1 * 2f64.powf(k as f64 / 20.0)))
            .collect();
        for h in hs {
            cache.volumes(&pts, h, &mut a);
            akinci_volumes(&pts, h, &mut b);
            assert_eq!(a.len(), pts.len());
            for (x, y) in a.iter().zip(&b) {
                assert!((x - y).abs() <= 1e-10 * y, "h {h}: {x} vs {y}");
            }
            assert!(cache.reach >= h && cache.reach <= StaticVolumes::SHRINK * h);
        }
        assert!(cache.heap_bytes() > 0);
        // A larger box at h = 2 spacings: the points of a face's interior
        // share a class, the rest sit in a few per edge and corner
        let big = sample_container(Vector3::zeros(), Vector3::new(1.0, 0.6, 0.6), 0.025);
        let mut vb = Vec::new();
        let mut cb = StaticVolumes::default();
        cb.volumes(&big, 0.05, &mut vb);
        assert!(
            cb.classes() * 10 < big.len(),
            "{} classes of {}",
            cb.classes(),
            big.len()
        );
        cache.clear();
        assert_eq!(cache.heap_bytes(), 0);
    }

    /// Rounding to 40 bits of mantissa: within 2^-41 relative, and values an
    /// ulp apart (away from a rounding boundary) become equal.
    #[test]
    fn round_mantissa_merges_last_bit_differences() {
        for x in [0.05f64, 0.1, 0.0707, 0.123456789, 1.5, 3.0] {
            let y = round_mantissa(x);
            assert!((y - x).abs() <= x * 2f64.powi(-41), "{x} -> {y}");
            assert_eq!(y.to_bits() & ((1 << 12) - 1), 0);
            let up = f64::from_bits(x.to_bits() + 1);
            assert_eq!(round_mantissa(up), y, "{x}");
        }
        assert_eq!(round_mantissa(0.0), 0.0);
    }

    /// One tool of each shape, sizes 1–5 spacings at dx 0.02 m.
    fn test_shapes() -> [ToolShape; 4] {
        [
            ToolShape::Sphere { radius: 0.1 },
            ToolShape::Box {
                half_extents: [0.05, 0.1, 0.02],
            },
            ToolShape::Cylinder {
                radius: 0.05,
                half_length: 0.1,
            },
            ToolShape::Capsule {
                radius: 0.05,
                half_length: 0.1,
            },
        ]
    }

    /// With an inset, the samples lie on the surface moved inward by it;
    /// a half-size under twice the inset shrinks to half instead.
    #[test]
    fn inset_tools_are_sampled_inside_their_surface() {
        let (dx, inset) = (0.02, 0.005);
        for shape in test_shapes() {
            let pts = sample_tool(&shape, dx, inset).points;
            assert!(pts.len() > 20, "{shape:?}");
            for p in &pts {
                assert!(tool_contains(&shape, p, 1e-9 - inset), "{shape:?} {p}");
                assert!(!tool_contains(&shape, p, -1e-6 - inset), "{shape:?} {p}");
            }
        }
        let thin = inset_shape(
            &ToolShape::Box {
                half_extents: [0.1, 0.1, 0.004],
            },
            inset,
        );
        assert_eq!(
            thin,
            ToolShape::Box {
                half_extents: [0.095, 0.095, 0.002]
            }
        );
        assert_eq!(tool_seed_margin(dx, inset), 0.005);
    }

    /// The boundary's share of a fluid particle's density 0.65 spacings
    /// above a flat layer (where the settled fluid sits), averaged over
    /// the particle's position across the layer's cell: with Akinci's
    /// volumes it follows the layer's own density (−21 % at 1.33 spacings,
    /// +14 % at 0.75, against the layer at the fluid's spacing); times
    /// `area_gain` it is the same within 0.5 % (a quadrature of the
    /// smooth kernel at that height, exact to 1e-4 on these lattices by
    /// the sums of docs/forces.md; the margin covers the finite patch).
    #[test]
    fn a_flat_layer_stands_for_the_same_fluid_whatever_its_sampling() {
        let (dx, h) = (0.02, 0.04);
        let share = |s: f64, weighed: bool| {
            let n = 24;
            let pts: Vec<Vector3<f64>> = (0..n * n)
                .map(|k| Vector3::new((k % n) as f64 * s, (k / n) as f64 * s, 0.0))
                .collect();
            let mut v = Vec::new();
            akinci_volumes(&pts, h, &mut v);
            let gain = if weighed {
                area_gain(s * s, dx, h)
            } else {
                1.0
            };
            let centre = (n / 2) as f64 * s;
            let mut sum = 0.0;
            for (i, j) in (0..16).map(|k| (k % 4, k / 4)) {
                let p = Vector3::new(
                    centre + i as f64 * s / 4.0,
                    centre + j as f64 * s / 4.0,
                    0.65 * dx,
                );
                for (q, vb) in pts.iter().zip(&v) {
                    sum += gain * vb * kernel::w((p - q).norm(), h);
                }
            }
            sum / 16.0
        };
        let reference = share(dx, false);
        assert!((area_gain(dx * dx, dx, h) - 1.0).abs() < 1e-15);
        for f in [0.75, 0.875, 1.167, 1.33] {
            let akinci = share(f * dx, false) / reference;
            let weighed = share(f * dx, true) / reference;
            assert!((akinci - 1.0).abs() > 0.07, "{f}: {akinci}");
            assert!((weighed - 1.0).abs() < 0.005, "{f}: {weighed}");
        }
    }

    /// Each sample's area: a box face's is its lattice cell, an edge's the
    /// mean of its faces', a sphere's and a cylinder's side the surface
    /// over their count.
    #[test]
    fn samples_carry_the_area_of_their_pattern() {
        let dx = 0.03;
        let b = sample_surface(
            &ToolShape::Box {
                half_extents: [0.05, 0.05, 0.1],
            },
            dx,
        );
        // 0.1 m in 3 steps, 0.2 m in 7
        let (sx, sz) = (0.1 / 3.0, 0.2 / 7.0);
        let mut seen = [false; 3];
        for (p, &c) in b.points.iter().zip(&b.class) {
            let on = [p.x.abs() > 0.049, p.y.abs() > 0.049, p.z.abs() > 0.099];
            let faces: Vec<f64> = (0..3)
                .filter(|&k| on[k])
                .map(|k| if k == 2 { sx * sx } else { sx * sz })
                .collect();
            let want = faces.iter().sum::<f64>() / faces.len() as f64;
            assert!((b.areas[c as usize] - want).abs() < 1e-15, "{p}");
            seen[faces.len() - 1] = true;
        }
        assert_eq!(seen, [true; 3], "faces, edges and corners");
        let r = 0.05;
        let s = sample_surface(&ToolShape::Sphere { radius: r }, dx);
        assert_eq!(s.areas.len(), 1);
        assert!((s.areas[0] * s.points.len() as f64 - 4.0 * PI * r * r).abs() < 1e-12);
        let c = sample_surface(
            &ToolShape::Cylinder {
                radius: r,
                half_length: 0.1,
            },
            dx,
        );
        let capsule = sample_surface(
            &ToolShape::Capsule {
                radius: r,
                half_length: 0.1,
            },
            dx,
        );
        for l in [&b, &s, &c, &capsule] {
            assert!(l.areas.len() <= MAX_AREA_CLASSES);
            assert!(l.class.iter().all(|&k| (k as usize) < l.areas.len()));
        }
        let side = c.class.iter().filter(|&&k| k == 0).count() as f64;
        assert!((c.areas[0] * side - 2.0 * PI * r * 0.2 * 6.0 / 7.0).abs() < 1e-12);
        assert_eq!(c.areas.len(), 2);
    }

    /// A point inside each shape leaves through the nearest point of its
    /// surface: on the surface (within 1e-12 m), along a unit normal that
    /// points out (a step along it leaves the shape), no farther than the
    /// point's own distance to a face or the axis allows; outside, none.
    #[test]
    fn points_inside_a_tool_leave_through_its_nearest_surface() {
        for shape in test_shapes() {
            let (mut n_in, mut state) = (0, 0x9e37_79b9_7f4a_7c15u64);
            // a fixed scatter over a box around the shape (xorshift64)
            let mut u = || {
                state ^= state << 13;
                state ^= state >> 7;
                state ^= state << 17;
                (state >> 11) as f64 / (1u64 << 53) as f64 - 0.5
            };
            for _ in 0..4000 {
                let p = Vector3::new(0.3 * u(), 0.3 * u(), 0.5 * u());
                match surface_exit(&shape, &p) {
                    None => assert!(!tool_contains(&shape, &p, 0.0)),
                    Some((q, n)) => {
                        n_in += 1;
                        assert!((n.norm() - 1.0).abs() < 1e-12, "{shape:?} {p}");
                        assert!(tool_contains(&shape, &q, 1e-12), "{shape:?} {p} -> {q}");
                        assert!(
                            !tool_contains(&shape, &(q + 1e-9 * n), 0.0),
                            "{shape:?} {p} -> {q}"
                        );
                        assert!((q - p).dot(&n) >= 0.0, "{shape:?} {p}: moved in");
                    }
                }
            }
            assert!(n_in > 20, "{shape:?}: {n_in} points inside");
        }
        // the centre leaves along +z
        let (q, n) = surface_exit(&ToolShape::Sphere { radius: 0.1 }, &Vector3::zeros()).unwrap();
        assert_eq!((q, n), (Vector3::new(0.0, 0.0, 0.1), Vector3::z()));
    }

    #[test]
    fn tools_are_sampled_on_their_surface() {
        let dx = 0.02;
        for shape in test_shapes() {
            let pts = sample_tool(&shape, dx, 0.0).points;
            assert!(pts.len() > 20, "{shape:?}");
            for p in &pts {
                assert!(tool_contains(&shape, p, 1e-9), "{shape:?} {p}");
                assert!(!tool_contains(&shape, p, -1e-6), "{shape:?} {p} is inside");
            }
        }
    }
}
