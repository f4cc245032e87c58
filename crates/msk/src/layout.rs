//! Named blocks of the problem's vectors (CasADi's variable handles): a [`Block`] is where one
//! kind of variable or constraint row lives, so the functions read `layout.v.of(pt.x)` and a
//! solution is read through the same handle, never through index arithmetic in a study.

use std::ops::Range;

/// A contiguous block of a vector: `len` entries from `start`.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct Block {
    pub start: usize,
    pub len: usize,
}

impl Block {
    pub fn range(&self) -> Range<usize> {
        self.start..self.start + self.len
    }
    /// The block's entries of `v`.
    #[inline]
    pub fn of<'a, T>(&self, v: &'a [T]) -> &'a [T] {
        &v[self.range()]
    }
    #[inline]
    pub fn of_mut<'a, T>(&self, v: &'a mut [T]) -> &'a mut [T] {
        &mut v[self.range()]
    }
    /// Index of the block's `k`-th entry in the whole vector.
    #[inline]
    pub fn at(&self, k: usize) -> usize {
        debug_assert!(k < self.len);
        self.start + k
    }
}

/// Builds consecutive blocks.
#[derive(Default)]
pub(crate) struct Blocks {
    next: usize,
}

impl Blocks {
    pub(crate) fn take(&mut self, len: usize) -> Block {
        let b = Block {
            start: self.next,
            len,
        };
        self.next += len;
        b
    }
    pub(crate) fn total(&self) -> usize {
        self.next
    }
}

/// The sizes a [`Layout`] is made from.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct Counts {
    pub nq: usize,
    /// Muscles with the 2022 paper's states ([`crate::MuscleActuator`]).
    pub muscles: usize,
    /// Rigid-tendon muscles with explicit activation ([`crate::PathMuscle`]).
    pub path_muscles: usize,
    pub actuators: usize,
    pub grf_points: usize,
    pub implicit: bool,
}

/// Where every variable and path-constraint row of the 2022 formulation lives.
#[derive(Clone, Debug, Default, PartialEq, Eq)]
pub struct Layout {
    /// States: coordinates q, speeds v (= q̇), normalised tendon forces F̃T, activations a,
    /// activations of the path muscles ([`crate::PathMuscle`]).
    pub q: Block,
    pub v: Block,
    pub tendon_force: Block,
    pub activation: Block,
    pub path_activation: Block,
    /// Controls: the path muscles' excitations, coordinate actuators (model order), u_v̇, u_F̃T,
    /// u_ȧ, u_GRF (x, y, z of each GRF point: each sphere or each foot,
    /// [`crate::GrfControls`]).
    pub excitation: Block,
    pub actuators: Block,
    pub acceleration: Block,
    pub tendon_force_rate: Block,
    pub activation_rate: Block,
    pub grf: Block,
    /// Path rows: skeletal dynamics (one per coordinate), Hill equilibrium, activation lower
    /// (eq. 1.7) and upper (eq. 1.8) rows, GRF consistency (3 per foot).
    pub skeletal: Block,
    pub hill: Block,
    pub deactivation: Block,
    pub activation_bound: Block,
    pub grf_consistency: Block,
    pub n_states: usize,
    pub n_controls: usize,
    pub n_path: usize,
}

impl Layout {
    /// The layout of a model's sizes; `counts.implicit`: with the acceleration controls and
    /// the skeletal rows ([`crate::DynamicsForm::Implicit`]), both blocks empty otherwise.
    pub fn new(counts: Counts) -> Self {
        let Counts {
            nq,
            muscles: n_muscles,
            path_muscles,
            actuators: n_actuators,
            grf_points: n_grf_points,
            implicit,
        } = counts;
        let n_implicit = if implicit { nq } else { 0 };
        let mut s = Blocks::default();
        let (q, v) = (s.take(nq), s.take(nq));
        let (tendon_force, activation) = (s.take(n_muscles), s.take(n_muscles));
        let path_activation = s.take(path_muscles);
        let mut c = Blocks::default();
        let excitation = c.take(path_muscles);
        let actuators = c.take(n_actuators);
        let acceleration = c.take(n_implicit);
        let tendon_force_rate = c.take(n_muscles);
        let activation_rate = c.take(n_muscles);
        let grf = c.take(3 * n_grf_points);
        let mut p = Blocks::default();
        let skeletal = p.take(n_implicit);
        let hill = p.take(n_muscles);
        let deactivation = p.take(n_muscles);
        let activation_bound = p.take(n_muscles);
        let grf_consistency = p.take(3 * n_grf_points);
        Self {
            q,
            v,
            tendon_force,
            activation,
            path_activation,
            excitation,
            actuators,
            acceleration,
            tendon_force_rate,
            activation_rate,
            grf,
            skeletal,
            hill,
            deactivation,
            activation_bound,
            grf_consistency,
            n_states: s.total(),
            n_controls: c.total(),
            n_path: p.total(),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Blocks tile each vector without gaps or overlaps, in the documented order.
    #[test]
    fn blocks_tile_the_vectors() {
        let l = Layout::new(Counts {
            nq: 37,
            muscles: 92,
            actuators: 31,
            grf_points: 2,
            implicit: true,
            ..Counts::default()
        });
        assert_eq!(l.n_states, 2 * 37 + 2 * 92);
        assert_eq!(l.tendon_force.start, 74);
        assert_eq!(l.activation.range(), 166..258);
        assert_eq!(l.n_controls, 31 + 37 + 2 * 92 + 6);
        assert_eq!(l.grf.range(), (31 + 37 + 184)..(31 + 37 + 184 + 6));
        assert_eq!(l.n_path, 37 + 3 * 92 + 6);
        let x: Vec<usize> = (0..l.n_states).collect();
        assert_eq!(l.v.of(&x)[0], 37);
        assert_eq!(l.activation.at(91), 257);
        let e = Layout::new(Counts {
            nq: 37,
            actuators: 37,
            grf_points: 2,
            ..Counts::default()
        });
        assert_eq!((e.acceleration.len, e.skeletal.len), (0, 0));
        assert_eq!(e.grf.range(), 37..43);
        assert_eq!((e.n_controls, e.n_path), (43, 6));
        // Moco's 2D walking shape: path-muscle activations after the speeds, their excitations
        // first among the controls.
        let m = Layout::new(Counts {
            nq: 10,
            path_muscles: 18,
            actuators: 1,
            ..Counts::default()
        });
        assert_eq!(m.path_activation.range(), 20..38);
        assert_eq!((m.excitation.range(), m.actuators.range()), (0..18, 18..19));
        assert_eq!((m.n_states, m.n_controls, m.n_path), (38, 19, 0));
    }
}
