//! Verlet neighbour lists: the test of whether the current lists still
//! hold every pair within h, and their rebuild (particles sorted by cell,
//! candidates scanned in f32 by `scan`, lists stored compactly by
//! `pair_list`).

pub(super) mod pair_list;
pub(super) mod scan;

use super::records::{LANES, R4};
use super::{Solver, CHUNK, V3};
use pair_list::PairList;
use rayon::prelude::*;
use scan::Pos32;

/// Verlet skin as a fraction of h: lists hold pairs closer than h·(1 + SKIN)
/// and are reused until a particle may have moved (or h grown) into the skin.
const SKIN: f64 = 0.2;

/// Cells scanned on each side in the list build (cells of R / REACH):
/// reach 2 (125 cells of R/2) measured no faster than 27 cells of R here.
const REACH: usize = 1;

/// Neighbour lists of one chunk of fluid particles (CSR, 16-bit where the
/// chunk's indices allow: `pair_list`).
#[derive(Debug, Clone, Default)]
pub(super) struct NbrChunk {
    pub(super) start: usize,
    /// Fluid neighbours.
    pub(super) f: PairList,
    /// Boundary neighbours (walls in wall-record order, then tools).
    pub(super) b: PairList,
}

/// One worker's 32-bit lists of the chunk it is building, before they are
/// stored compactly: (fluid indices, fluid ends, boundary indices,
/// boundary ends).
#[derive(Default)]
struct BuildScratch {
    f: Vec<u32>,
    f_end: Vec<u32>,
    b: Vec<u32>,
    b_end: Vec<u32>,
}

/// The workers' build scratch, one per thread index of the pool, all sized
/// before each build for the largest chunk of the build before, so a build
/// allocates only when a chunk outgrows all of those: the same in every
/// run, whichever thread builds which chunk (thread-local buffers grew
/// when their thread first met a large chunk, at scheduling-dependent
/// steps; docs/performance.md, "Allocation inside a step").
#[derive(Default)]
pub(in crate::solver) struct ListScratch {
    per_thread: Vec<Padded>,
    /// Entries of the largest chunk's fluid and boundary lists at the last
    /// build.
    need: (usize, usize),
}

/// A thread's scratch on cache lines of its own: the `Vec` lengths change
/// at every push, and two threads' on one line would contend for it. The
/// lock is never contended (one thread per index, no nested build on a
/// thread); it makes the sharing safe at the cost of one uncontended lock
/// per chunk.
#[derive(Default)]
#[repr(align(128))]
struct Padded(std::sync::Mutex<BuildScratch>);

impl ListScratch {
    /// Room a buffer keeps beyond the last build's largest chunk: an
    /// eighth, and a scan's candidates (`scan::reserve_list` grows a buffer
    /// that has less than a run of cells plus a SIMD block free).
    fn room(need: usize) -> usize {
        need + need / 8 + 4096
    }

    /// One buffer per thread of a pool of `threads`, each sized for the
    /// last build's largest chunk.
    fn prepare(&mut self, threads: usize) {
        if self.per_thread.len() < threads {
            self.per_thread.resize_with(threads, Default::default);
        }
        let (f, b) = (Self::room(self.need.0), Self::room(self.need.1));
        for m in &mut self.per_thread {
            let s = m.0.get_mut().unwrap_or_else(|e| e.into_inner());
            s.f.reserve(f.saturating_sub(s.f.len()));
            s.b.reserve(b.saturating_sub(s.b.len()));
            s.f_end.reserve(CHUNK);
            s.b_end.reserve(CHUNK);
        }
    }
}

/// What the current neighbour lists were built for.
#[derive(Debug, Clone, Default)]
pub(super) struct ListState {
    pub(super) valid: bool,
    /// List radius R = h·(1 + SKIN) at the build [m].
    pub(super) radius: f64,
    pub(super) n: usize,
    pub(super) nb: usize,
    pub(super) nw: usize,
    pub(super) boundaries: bool,
    /// Largest coordinate magnitude in the grids [m] (bounds the f32
    /// rounding of `pos32`).
    pub(super) extent: f64,
    /// Tool particle positions at the build.
    pub(super) ref_tool: Vec<V3>,
    /// Fluid positions at the build (cell order) and wall positions
    /// (wall-grid order) in f32, for the candidate scan and the validity
    /// test.
    pub(super) pos32: Pos32,
    pub(super) wall32: Pos32,
    /// Cell size the fluid and wall grids were shaped for.
    pub(super) grid_cell: f64,
    pub(super) wall_cell: f64,
    pub(super) rebuilds: u64,
}

/// Appends to `out`, in slot order, the tool particles of the tool grid's
/// slots `run` (boundary index = `sorted[slot] + off`) closer than √r2 to
/// `q`. Branch-free: every candidate is written and the length only
/// advances for the accepted ones. (Fluid and walls are scanned in f32 by
/// `scan::scan32`; tools are few and keep this scalar scan.)
#[inline(always)]
fn scan_tools(
    rec: &[R4],
    run: std::ops::Range<usize>,
    sorted: &[u32],
    off: u32,
    q: [f64; 3],
    r2: f64,
    out: &mut Vec<u32>,
) {
    scan::reserve_list(out, run.len() + LANES);
    let base = out.len();
    let dst = out.spare_capacity_mut();
    let mut k = 0;
    for s in run {
        let j = (sorted[s] + off) as usize;
        let p = &rec[j].0;
        let (dx, dy, dz) = (q[0] - p[0], q[1] - p[1], q[2] - p[2]);
        let d2 = dx * dx + dy * dy + dz * dz;
        dst[k].write(j as u32);
        k += (d2 < r2) as usize;
    }
    // SAFETY: the first k spare slots were written above.
    unsafe { out.set_len(base + k) };
}

/// The (at most 3² with REACH 1) rows of cells around a point, as slot ranges.
#[derive(Default)]
struct Rows {
    r: [(usize, usize); (2 * REACH + 1) * (2 * REACH + 1)],
    n: usize,
}

impl Rows {
    #[inline(always)]
    fn push(&mut self, a: usize, b: usize) {
        self.r[self.n] = (a, b);
        self.n += 1;
    }
    fn get(&self) -> &[(usize, usize)] {
        &self.r[..self.n]
    }
}

impl Solver {
    /// Makes the neighbour lists valid for the current state: reuses them
    /// (Verlet lists with a skin) unless a particle may have come within h
    /// of one not in its list, the particle set or h outgrew the lists.
    pub(super) fn neighbour_search(&mut self) {
        let hint = self.disp_hint.take();
        if !self.lists_valid(hint) {
            self.rebuild_lists();
        }
    }

    /// True if the lists built at radius R still hold every pair closer than
    /// the current h: h + 2·max fluid displacement < R (fluid–fluid and
    /// fluid–wall), h + max fluid + max tool displacement < R (fluid–tool).
    /// `hint`: the largest squared fluid displacement, if already measured
    /// for the current positions (by `quarantine_state`).
    pub(super) fn lists_valid(&self, hint: Option<f64>) -> bool {
        let nl = &self.nl;
        let n = self.fluid.len();
        if !nl.valid
            || nl.n != n
            || nl.boundaries != self.terms.boundaries
            || nl.nb != self.bnd.pos.len()
            || nl.nw != self.bnd.n_walls
            || nl.pos32.len() != n
        {
            return false;
        }
        let pos = &self.fluid.pos;
        let refp = &nl.pos32;
        // NaN → infinite: rebuild.
        let nan_inf = |d2: f64| if d2.is_nan() { f64::INFINITY } else { d2 };
        let max_d2 = |a: &[V3], b: &[V3]| -> f64 {
            a.iter()
                .zip(b)
                .fold(0.0f64, |m, (p, q)| m.max(nan_inf((p - q).norm_squared())))
        };
        // Fluid displacements are measured from the f32 copy of the build
        // positions, whose rounding (at most eps32·extent per particle) is
        // added to the largest one.
        let df2 = hint.unwrap_or_else(|| {
            self.pool.install(|| {
                pos.par_chunks(4 * CHUNK)
                    .enumerate()
                    .map(|(c, a)| {
                        a.iter().enumerate().fold(0.0f64, |m, (k, p)| {
                            let [x, y, z] = refp.get(c * 4 * CHUNK + k);
                            let d = p - V3::new(x as f64, y as f64, z as f64);
                            m.max(nan_inf(d.norm_squared()))
                        })
                    })
                    .reduce(|| 0.0, f64::max)
            })
        });
        let df = df2.sqrt() + f32::EPSILON as f64 * nl.extent;
        let lim = nl.radius * (1.0 - 1e-9);
        // (NaN displacements were mapped to ∞ above, so ≥ also catches them.)
        if self.h + 2.0 * df >= lim {
            return false;
        }
        if self.terms.boundaries && self.bnd.pos.len() > self.bnd.n_walls {
            let dt = max_d2(&self.bnd.pos[self.bnd.n_walls..], &nl.ref_tool).sqrt();
            if self.h + df + dt >= lim {
                return false;
            }
        }
        true
    }

    /// Sorts particles by cell (radius R = h·(1 + skin)) and builds the
    /// neighbour lists of all pairs closer than R (`pair_list`).
    pub(super) fn rebuild_lists(&mut self) {
        let h = self.h;
        let rad = h * (1.0 + SKIN);
        let r2 = rad * rad;
        let margin = V3::repeat(2.0 * rad + self.spacing);
        let (glo, ghi) = (self.lo - margin, self.hi + margin);
        if self.nl.grid_cell != rad {
            self.grid.reshape_for_radius(glo, ghi, rad, REACH);
            self.nl.grid_cell = rad;
        }
        self.grid.build(&self.fluid.pos);
        let fluid = &mut self.fluid;
        self.grid.apply_order(|order| fluid.permute_in_place(order));
        let use_bnd = self.terms.boundaries;
        let nw = self.bnd.n_walls;
        let nb = self.bnd.pos.len();
        if use_bnd {
            if self.nl.wall_cell != rad || self.nl.nw != nw {
                self.bnd.wall_grid.reshape_for_radius(glo, ghi, rad, REACH);
                self.bnd.wall_grid.build(&self.bnd.pos[..nw]);
                self.nl.wall_cell = rad;
                // The kernels' wall records follow the grid's cell order.
                self.bsoa.gen = 0;
                let walls = &self.bnd.pos;
                let order = self.bnd.wall_grid.sorted();
                self.nl.wall32.set(order.iter().map(|&k| walls[k as usize]));
            }
            // (No tools, no tool grid: its cells would span the domain.)
            if self.bnd.pos.len() > nw {
                self.bnd.tool_grid.reshape_for_radius(glo, ghi, rad, REACH);
                self.bnd.tool_grid.build(&self.bnd.pos[nw..]);
            }
        }
        let n = self.fluid.len();
        self.nl.pos32.set(self.fluid.pos.iter().copied());
        // The scan runs in f32. Its radius is widened by the f32 round-off
        // of coordinates up to `extent` (a few ulp) so that the lists hold
        // every pair closer than R in exact arithmetic; the extra pairs lie
        // beyond h, where every kernel term is exactly 0.
        let extent = glo.abs().max().max(ghi.abs().max());
        let slack = 8.0 * f32::EPSILON as f64 * (extent + rad);
        let r2_32 = ((rad + slack) * (rad + slack)) as f32;
        let nchunks = n.div_ceil(CHUNK);
        self.nbrs.resize_with(nchunks, NbrChunk::default);
        self.nbrs.truncate(nchunks);
        // Positions and masses in the kernels' layout, in the new order.
        self.fsoa.resize(n);
        self.fsoa.write_positions(&self.fluid.pos, &self.fluid.mass);
        self.records_fresh = true;
        self.refresh_boundary_soa();
        let pos = &self.fluid.pos;
        let (p32, w32) = (&self.nl.pos32, &self.nl.wall32);
        let brec = &self.bsoa.a;
        let grid = &self.grid;
        let bnd = &self.bnd;
        let (isa, wide_lists) = (self.isa, self.wide_lists);
        self.list_scratch.prepare(self.pool.current_num_threads());
        let scratch = &self.list_scratch.per_thread;
        self.pool.install(|| {
            self.nbrs.par_iter_mut().enumerate().for_each(|(c, nc)| {
                let start = c * CHUNK;
                let end = (start + CHUNK).min(n);
                nc.start = start;
                {
                    let t = rayon::current_thread_index().unwrap_or(0);
                    let s = &mut *scratch[t].0.lock().unwrap_or_else(|e| e.into_inner());
                    s.f.clear();
                    s.f_end.clear();
                    s.b.clear();
                    s.b_end.clear();
                    for i in start..end {
                        let p = pos[i];
                        let q = [p.x, p.y, p.z];
                        let q32 = p32.get(i);
                        // Fluid is in cell order: slots are indices.
                        let mut rows = Rows::default();
                        grid.for_each_row(&p, |a, b| rows.push(a, b));
                        scan::scan32(isa, p32, rows.get(), q32, r2_32, i, &mut s.f);
                        s.f_end.push(s.f.len() as u32);
                        if use_bnd {
                            // Wall records are in cell order too: slots are indices.
                            let mut rows = Rows::default();
                            bnd.wall_grid.for_each_row(&p, |a, b| rows.push(a, b));
                            scan::scan32(isa, w32, rows.get(), q32, r2_32, usize::MAX, &mut s.b);
                            if nb > nw {
                                let sorted = bnd.tool_grid.sorted();
                                bnd.tool_grid.for_each_row(&p, |a, b| {
                                    scan_tools(brec, a..b, sorted, nw as u32, q, r2, &mut s.b)
                                });
                            }
                        }
                        s.b_end.push(s.b.len() as u32);
                    }
                    nc.f.set(&s.f, &s.f_end, !wide_lists);
                    nc.b.set(&s.b, &s.b_end, !wide_lists);
                }
            });
        });
        self.list_scratch.need = self.nbrs.iter().fold((0, 0), |(f, b), c| {
            (f.max(c.f.entries()), b.max(c.b.entries()))
        });
        let nl = &mut self.nl;
        nl.extent = extent;
        nl.ref_tool.clear();
        nl.ref_tool.extend_from_slice(&self.bnd.pos[nw..]);
        nl.radius = rad;
        nl.n = n;
        nl.nb = nb;
        nl.nw = nw;
        nl.boundaries = use_bnd;
        nl.valid = true;
        nl.rebuilds += 1;
    }
}
