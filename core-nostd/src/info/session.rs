//! MI evaluations on one borrowed particle set that share work between calls.
//!
//! Invariant: each result has the bits of a fresh call of the engine's own
//! method: the only work reused is the fast pairwise path's first-vehicle side,
//! for bit-identical positions, while the borrow keeps the particles fixed.

use super::{Mi, MiError, MiResult, MiScratch};
use crate::filter::ParticleFilter;
use crate::sensor::Sensor;
use nalgebra::Vector2;

/// MI evaluations on one particle set that share work between calls
/// ([`Mi::session`]); each result is the one the engine's own method gives.
#[derive(Debug)]
pub struct MiSession<
    'a,
    's,
    S: Sensor,
    const N: usize,
    const D: usize,
    const QMAX: usize,
    const TAPS: usize,
    const W: usize,
> {
    mi: Mi<'a, S, QMAX, TAPS>,
    filter: &'s ParticleFilter<N, D>,
    scratch: &'s mut MiScratch<N, W>,
}

impl<
        S: Sensor,
        const N: usize,
        const D: usize,
        const QMAX: usize,
        const TAPS: usize,
        const W: usize,
    > MiSession<'_, '_, S, N, D, QMAX, TAPS, W>
{
    /// [`Mi::single`] on the session's filter.
    pub fn single(&mut self, at: Vector2<f32>) -> Result<MiResult, MiError> {
        self.mi.single_in(self.filter, at, self.scratch)
    }

    /// [`Mi::pair`] on the session's filter, the first vehicle's side reused from
    /// the previous pair if `a` is bit-identical.
    pub fn pair(&mut self, a: Vector2<f32>, b: Vector2<f32>) -> Result<MiResult, MiError> {
        self.mi.pair_in(self.filter, a, b, self.scratch)
    }

    /// [`Mi::joint`] on the session's filter.
    pub fn joint(&mut self, team: &[Vector2<f32>]) -> Result<MiResult, MiError> {
        self.mi.joint_in(self.filter, team, self.scratch)
    }
}

impl<'a, S: Sensor, const QMAX: usize, const TAPS: usize> Mi<'a, S, QMAX, TAPS> {
    /// A session of evaluations on `filter`, which it keeps borrowed: while the
    /// particles cannot change, the fast pairwise path computes each first-vehicle
    /// side once and reuses it for every pair with the same first position (the
    /// planner's pattern: its own position fixed while a teammate's moves).
    pub fn session<'s, const N: usize, const D: usize, const W: usize>(
        &self,
        filter: &'s ParticleFilter<N, D>,
        scratch: &'s mut MiScratch<N, W>,
    ) -> MiSession<'a, 's, S, N, D, QMAX, TAPS, W> {
        // The scratch may hold another filter's side.
        scratch.side = None;
        MiSession {
            // Field by field: `Mi` is `Copy` only for a `Copy` sensor.
            mi: Mi {
                sensor: self.sensor,
                quad: self.quad,
                pair_quad: self.pair_quad,
                method: self.method,
            },
            filter,
            scratch,
        }
    }
}
