//! The fluid's state, struct of arrays, and its in-place reordering into
//! cell order.

use super::V3;

/// Fluid particle state, struct of arrays. Index order changes every step
/// (particles are sorted by grid cell for locality); `id` follows them.
#[derive(Debug, Clone, Default)]
pub struct FluidParticles {
    /// Position [m].
    pub pos: Vec<V3>,
    /// Velocity [m/s].
    pub vel: Vec<V3>,
    /// Mass [kg] (ramps during transitions).
    pub mass: Vec<f64>,
    /// Mass at the start of the running transition [kg].
    pub mass_start: Vec<f64>,
    /// Mass at the end of the running transition [kg].
    pub mass_target: Vec<f64>,
    /// Density from the last step [kg/m³].
    pub density: Vec<f64>,
    /// Pressure from the last step [Pa].
    pub pressure: Vec<f64>,
    /// Stable identifier.
    pub id: Vec<u32>,
}

impl FluidParticles {
    pub fn len(&self) -> usize {
        self.pos.len()
    }
    pub fn is_empty(&self) -> bool {
        self.pos.is_empty()
    }

    /// Appends a particle at rest.
    pub fn push(&mut self, pos: V3, vel: V3, mass: f64, id: u32) {
        self.pos.push(pos);
        self.vel.push(vel);
        self.mass.push(mass);
        self.mass_start.push(mass);
        self.mass_target.push(mass);
        self.density.push(0.0);
        self.pressure.push(0.0);
        self.id.push(id);
    }

    /// Keeps the particles for which `keep` is true, in order.
    pub fn retain_by(&mut self, keep: &[bool]) {
        fn f<T: Copy>(v: &mut Vec<T>, keep: &[bool]) {
            let mut k = 0;
            for i in 0..v.len() {
                if keep[i] {
                    v[k] = v[i];
                    k += 1;
                }
            }
            v.truncate(k);
        }
        f(&mut self.pos, keep);
        f(&mut self.vel, keep);
        f(&mut self.mass, keep);
        f(&mut self.mass_start, keep);
        f(&mut self.mass_target, keep);
        f(&mut self.density, keep);
        f(&mut self.pressure, keep);
        f(&mut self.id, keep);
    }

    /// Drops spare capacity (the pushes of construction leave up to half).
    pub(super) fn shrink_to_fit(&mut self) {
        self.pos.shrink_to_fit();
        self.vel.shrink_to_fit();
        self.mass.shrink_to_fit();
        self.mass_start.shrink_to_fit();
        self.mass_target.shrink_to_fit();
        self.density.shrink_to_fit();
        self.pressure.shrink_to_fit();
        self.id.shrink_to_fit();
    }

    /// All of particle i's fields.
    #[inline]
    fn get(&self, i: usize) -> ParticleRow {
        ParticleRow {
            pos: self.pos[i],
            vel: self.vel[i],
            mass: self.mass[i],
            mass_start: self.mass_start[i],
            mass_target: self.mass_target[i],
            density: self.density[i],
            pressure: self.pressure[i],
            id: self.id[i],
        }
    }

    #[inline]
    fn set(&mut self, i: usize, r: ParticleRow) {
        self.pos[i] = r.pos;
        self.vel[i] = r.vel;
        self.mass[i] = r.mass;
        self.mass_start[i] = r.mass_start;
        self.mass_target[i] = r.mass_target;
        self.density[i] = r.density;
        self.pressure[i] = r.pressure;
        self.id[i] = r.id;
    }

    /// Reorders the particles so that new particle i is old particle
    /// `order[i]` (a permutation of 0..len), in place: each cycle of the
    /// permutation is followed once, with one particle held aside, so no
    /// array is copied. `order` is overwritten (entries become u32::MAX as
    /// they are done).
    pub(super) fn permute_in_place(&mut self, order: &mut [u32]) {
        const DONE: u32 = u32::MAX;
        assert_eq!(order.len(), self.len());
        for i in 0..order.len() {
            let first = order[i];
            if first == DONE {
                continue;
            }
            if first as usize == i {
                order[i] = DONE;
                continue;
            }
            let held = self.get(i);
            let mut j = i;
            loop {
                let k = order[j] as usize;
                order[j] = DONE;
                if k == i {
                    self.set(j, held);
                    break;
                }
                let r = self.get(k);
                self.set(j, r);
                j = k;
            }
        }
    }
}

/// One particle's fields, while `FluidParticles::permute_in_place` moves it.
#[derive(Clone, Copy)]
struct ParticleRow {
    pos: V3,
    vel: V3,
    mass: f64,
    mass_start: f64,
    mass_target: f64,
    density: f64,
    pressure: f64,
    id: u32,
}
