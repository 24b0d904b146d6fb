//! Kinematic tools and the container's walls as Akinci boundary particles:
//! tool motion toward commanded targets, boundary volumes and Ψ for the
//! current h, and the boundary's kernel records.

use super::records::R4;
use super::{Solver, V3};
use crate::boundary;
use crate::grid::CellGrid;
use crate::kernel;
use crate::params::{ParamError, ToolVolumes};
use crate::scene::ToolSpec;
use nalgebra::{Isometry3, UnitQuaternion};

/// Force and torque the fluid exerts on a tool, world frame; the torque is
/// about the tool frame's origin.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct Wrench {
    /// Force [N].
    pub force: V3,
    /// Torque [N·m].
    pub torque: V3,
}

/// A kinematic tool and its boundary particles.
#[derive(Debug, Clone)]
pub struct Tool {
    pub spec: ToolSpec,
    /// Current pose (world ← tool).
    pub pose: Isometry3<f64>,
    /// Commanded pose, approached at the speed limits.
    pub target: Isometry3<f64>,
    /// Linear velocity of the tool origin [m/s].
    pub velocity: V3,
    /// Angular velocity [rad/s].
    pub angular_velocity: V3,
    /// Surface samples in the tool frame, with the area each stands for.
    pub layer: boundary::Layer,
    /// Akinci volumes of the samples for the current h [m³], times their
    /// area gain with `tool_volumes: area`.
    pub volumes: Vec<f64>,
    /// Fluid's wrench on the tool, mean over the last step's sub-steps.
    pub wrench: Wrench,
}

/// Largest rotation rate of a tool approaching its commanded orientation [rad/s].
pub const MAX_TOOL_ANGULAR_SPEED: f64 = 20.0;

/// Boundary particles: the container's (static, first) then the tools'.
#[derive(Debug, Clone, Default)]
pub(super) struct Boundary {
    pub(super) pos: Vec<V3>,
    /// Velocities of the tool particles (boundary index − n_walls); the
    /// container's walls are at rest.
    pub(super) vel: Vec<V3>,
    /// Pseudo-mass Ψ_b = ρ0 V_b of the tool particles (boundary index −
    /// n_walls) [kg]. A wall's Ψ is `wall_rho0 · wall_volumes[b]`, computed
    /// where its kernel record is written.
    pub(super) psi: Vec<f64>,
    /// ρ0·κ of the last Ψ refresh [kg/m³].
    pub(super) wall_rho0: f64,
    /// Tool of each tool particle (boundary index − n_walls).
    pub(super) owner: Vec<u16>,
    pub(super) n_walls: usize,
    pub(super) wall_volumes: Vec<f64>,
    /// Wall pairs for the volumes while a transition changes h.
    pub(super) wall_pairs: boundary::StaticVolumes,
    pub(super) wall_grid: CellGrid,
    pub(super) tool_grid: CellGrid,
    /// Scratch of the tools' volumes (kept: a transition computes them at
    /// every step).
    pub(super) volume_grid: CellGrid,
    /// h the volumes were computed for.
    pub(super) volumes_h: f64,
}

impl Solver {
    /// Commands a tool pose. The tool moves there at most at
    /// `max_tool_speed` and `MAX_TOOL_ANGULAR_SPEED`; its velocity is the
    /// motion per step. Non-finite poses are refused.
    pub fn set_tool_target(&mut self, tool: usize, pose: Isometry3<f64>) -> Result<(), ParamError> {
        let t = self
            .tools
            .get_mut(tool)
            .ok_or_else(|| ParamError::new("tool", format!("no tool with index {tool}")))?;
        let ok = pose.translation.vector.iter().all(|x| x.is_finite())
            && pose.rotation.coords.iter().all(|x| x.is_finite());
        if !ok {
            return Err(ParamError::new("pose", "non-finite pose"));
        }
        t.target = pose;
        Ok(())
    }

    /// Index of the tool with this name.
    pub fn tool_index(&self, name: &str) -> Option<usize> {
        self.tools.iter().position(|t| t.spec.name == name)
    }

    /// Ψ_b = κ·ρ0·V_b with κ = Σ_plane w / Σ_lattice w at the wall spacing
    /// and current h: calibrates Akinci's volumes so that a flat wall layer
    /// sampled at the fluid spacing stands in exactly for the missing fluid
    /// layer (the initial lattice then has ρ0 next to flat walls, instead of
    /// ~8 % over-density and a pressure burst at t = 0).
    pub(super) fn refresh_psi(&mut self) {
        // A layer's density gain depends on its spacing against h: the
        // walls keep the initial spacing, the tools have their own.
        let kappa = |d: f64| kernel::plane_lattice_sum(d, self.h) / kernel::lattice_sum(d, self.h);
        let rho0 = self.params.rest_density * kappa(self.spacing);
        let tool_rho0 = self.params.rest_density * kappa(self.tool_spacing);
        self.bnd_gen += 1;
        self.bnd.wall_rho0 = rho0;
        let mut k = 0;
        for t in &self.tools {
            for v in &t.volumes {
                self.bnd.psi[k] = tool_rho0 * v;
                k += 1;
            }
        }
    }

    /// Recomputes Akinci volumes and the wall grid for the current h.
    pub(super) fn refresh_boundary_volumes(&mut self) {
        let h = self.h;
        let nw = self.bnd.n_walls;
        let (bnd, tools) = (&mut self.bnd, &mut self.tools);
        let cached = self.transition.is_some();
        let (area_weighed, dx) = (
            self.params.tool_volumes == ToolVolumes::Area,
            self.tool_spacing,
        );
        self.pool.install(|| {
            // While a transition runs, h changes at every step: the walls'
            // pairs are kept. Otherwise (the start, the end of a transition)
            // the grid sum, and the pairs are freed.
            if cached {
                bnd.wall_pairs
                    .volumes(&bnd.pos[..nw], h, &mut bnd.wall_volumes);
            } else {
                bnd.wall_pairs.clear();
                boundary::akinci_volumes(&bnd.pos[..nw], h, &mut bnd.wall_volumes);
            }
            for t in tools.iter_mut() {
                let mut v = std::mem::take(&mut t.volumes);
                boundary::akinci_volumes_in(&mut bnd.volume_grid, &t.layer.points, h, &mut v);
                if area_weighed {
                    // a few classes per tool: one lattice sum each, on the
                    // stack (no allocation inside a step)
                    let mut gain = [1.0; boundary::MAX_AREA_CLASSES];
                    for (g, &a) in gain.iter_mut().zip(&t.layer.areas) {
                        *g = boundary::area_gain(a, dx, h);
                    }
                    for (v, &c) in v.iter_mut().zip(&t.layer.class) {
                        *v *= gain[c as usize];
                    }
                }
                t.volumes = v;
            }
        });
        let nt: usize = self.tools.iter().map(|t| t.layer.points.len()).sum();
        self.bnd.psi.resize(nt, 0.0);
        self.bnd.pos.truncate(nw);
        self.bnd.vel.clear();
        self.bnd.owner.clear();
        for (k, t) in self.tools.iter().enumerate() {
            for p in &t.layer.points {
                self.bnd
                    .pos
                    .push(t.pose.rotation * p + t.pose.translation.vector);
                self.bnd.vel.push(V3::zeros());
                self.bnd.owner.push(k as u16);
            }
        }
        self.refresh_psi();
        self.bnd.volumes_h = h;
    }

    /// Puts fluid that crossed a tool's boundary layer back on it, as the
    /// container's faces do: under the column's pressure (most at the
    /// start, while the seeded fluid first compresses) particles pass
    /// between a single layer's samples, and inside they weighed on the
    /// tool from within (15–20 % of ρ0·g·V at β/4, docs/forces.md). The
    /// particle moves to the nearest point of the layer's surface (10⁻³ h
    /// outside it) and loses
    /// the velocity that carries it in, relative to the tool's surface
    /// there; that impulse goes into the tool's wrench (weighted as the
    /// sub-step's pair terms), so the coupling stays momentum-exact.
    /// Serial and in particle order: the same bits whatever the threads.
    /// Returns the particles moved.
    pub(super) fn clamp_out_of_tools(&mut self, dt: f64, wrench_weight: f64) -> usize {
        if self.tools.is_empty() || !self.terms.boundaries || dt <= 0.0 {
            return 0;
        }
        let (inset, h) = (self.params.tool_inset * self.tool_spacing, self.h);
        let f = &mut self.fluid;
        let mut moved = 0;
        for t in &mut self.tools {
            let layer = boundary::inset_shape(&t.spec.shape, inset);
            let reach = t.spec.bounding_radius();
            let inv = t.pose.inverse();
            let origin = t.pose.translation.vector;
            for i in 0..f.pos.len() {
                let x = f.pos[i];
                if (x - origin).norm_squared() >= reach * reach {
                    continue;
                }
                let local = inv * nalgebra::Point3::from(x);
                let Some((q, n)) = boundary::surface_exit(&layer, &local.coords) else {
                    continue;
                };
                let (q, n) = (t.pose * nalgebra::Point3::from(q), t.pose.rotation * n);
                // just outside the layer: on it, a particle could sit on a
                // sample (a pair at distance 0)
                let q = q.coords + n * (1e-3 * h);
                let r = q - origin;
                let surface_v = t.velocity + t.angular_velocity.cross(&r);
                let inward = (f.vel[i] - surface_v).dot(&n).min(0.0);
                let impulse = -f.mass[i] * inward * n;
                f.pos[i] = q;
                f.vel[i] += impulse / f.mass[i].max(f64::MIN_POSITIVE);
                let on_tool = -impulse / dt * wrench_weight;
                t.wrench.force += on_tool;
                t.wrench.torque += r.cross(&on_tool);
                moved += 1;
            }
        }
        moved
    }

    /// Moves tools one sub-step of length `dt` toward their targets, by
    /// `share` of the remaining way (1/(sub-steps left in the step), so a
    /// target set before the step is reached at its end at an even speed,
    /// not in the first sub-step), and places their boundary particles.
    pub(super) fn update_tool_particles(&mut self, dt: f64, share: f64) {
        if self.tools.is_empty() {
            return;
        }
        let vmax = self.params.max_tool_speed;
        for t in &mut self.tools {
            if dt > 0.0 {
                let d = (t.target.translation.vector - t.pose.translation.vector) * share;
                let dist = d.norm();
                let step = if dist > vmax * dt {
                    d * (vmax * dt / dist)
                } else {
                    d
                };
                let full: UnitQuaternion<f64> = t.target.rotation * t.pose.rotation.inverse();
                let rel = if share < 1.0 {
                    UnitQuaternion::identity().slerp(&full, share)
                } else {
                    full
                };
                let angle = rel.angle();
                let max_a = MAX_TOOL_ANGULAR_SPEED * dt;
                let rot = if angle > max_a {
                    UnitQuaternion::identity().slerp(&rel, max_a / angle)
                } else {
                    rel
                };
                t.velocity = step / dt;
                t.angular_velocity = rot.scaled_axis() / dt;
                t.pose.translation.vector += step;
                t.pose.rotation = rot * t.pose.rotation;
                t.pose.rotation.renormalize();
            }
        }
        let nw = self.bnd.n_walls;
        let mut k = nw;
        for t in &self.tools {
            for p in &t.layer.points {
                let world = t.pose.rotation * p + t.pose.translation.vector;
                self.bnd.pos[k] = world;
                self.bnd.vel[k - nw] = t.velocity
                    + t.angular_velocity
                        .cross(&(world - t.pose.translation.vector));
                k += 1;
            }
        }
    }

    /// Copies the boundary particles into the kernels' layout (walls only
    /// when they, their Ψ or their grid changed; tools every sub-step), plus
    /// the phantom. Wall slot k holds wall `wall_grid.sorted()[k]` (cell
    /// order, so the list build scans contiguous runs); tool slots are
    /// boundary indices.
    pub(super) fn refresh_boundary_soa(&mut self) {
        let nb = self.bnd.pos.len();
        let nw = self.bnd.n_walls;
        let b = &mut self.bsoa;
        let (alpha_b, alpha_floor) = (self.params.boundary_friction, self.params.floor_alpha());
        let with_b = alpha_b > 0.0 || alpha_floor > 0.0;
        let friction = (alpha_b, alpha_floor);
        let same_walls = b.gen == self.bnd_gen && b.len() == nb + 1 && b.friction == friction;
        let from = if same_walls && with_b != b.b.is_empty() {
            nw
        } else {
            0
        };
        // Wall particles below the bottom face are the floor's.
        let floor_z = self.lo.z;
        b.resize_boundary(nb + 1, with_b);
        let order = self.bnd.wall_grid.sorted();
        let order = (order.len() == nw).then_some(order);
        for k in from..nb {
            let src = match order {
                Some(o) if k < nw => o[k] as usize,
                _ => k,
            };
            let p = self.bnd.pos[src];
            let v = if k < nw {
                V3::zeros()
            } else {
                self.bnd.vel[k - nw]
            };
            let psi = if k < nw {
                self.bnd.wall_rho0 * self.bnd.wall_volumes[src]
            } else {
                self.bnd.psi[k - nw]
            };
            b.a[k] = R4([p.x, p.y, p.z, psi]);
            if with_b {
                let alpha = if k < nw && p.z < floor_z {
                    alpha_floor
                } else {
                    alpha_b
                };
                b.b[k] = R4([v.x, v.y, v.z, alpha]);
            }
        }
        b.set_phantom(nb);
        b.gen = self.bnd_gen;
        b.friction = friction;
    }
}
