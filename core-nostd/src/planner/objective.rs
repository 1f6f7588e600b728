//! The local objectives a vehicle maximizes on its turn: V_s minus the collision
//! penalty over beta (Eq. 26) in single mode, V_p (Eq. 21) minus the collision
//! and consensus penalties (Eqs. 24-27) over beta in pairwise mode.
//!
//! Invariant: the MI terms of V_p are evaluated once per distinct pair of
//! positions within a turn (`TermCache`), so moving one block of the team vector
//! recomputes only the terms that involve it.

use super::safety::{pair_penalty, Move};
use super::{head, head_mut, positions, Planner, TeamObjective};
use crate::optimize::{maximize_2d, maximize_blocks};
use nalgebra::Vector2;

impl<const V: usize> Planner<V> {
    pub(super) fn optimize_single(
        &self,
        controls: &mut [Vector2<f32>; V],
        beta: f32,
        objective: &mut impl TeamObjective,
    ) {
        let i = self.id();
        let others = self.next_states(&controls[..]);
        let penalty = &self.config.penalty;
        let (me, brake_i) = (self.team[i], &self.braked[i]);
        let opt = maximize_2d(
            |u| {
                let s = self.dynamics.step(&me, u);
                let mine = Move {
                    from: &me,
                    to: &s,
                    brake: brake_i,
                    margin: None,
                };
                let p: f32 = (0..self.n())
                    .filter(|&j| j != i)
                    .filter_map(|j| {
                        let them = Move::of(&self.team, &others, &self.braked, &self.margins, j)?;
                        Some(pair_penalty(penalty, &self.dynamics, mine, them))
                    })
                    .sum();
                objective.single(s.position) - p / beta
            },
            &self.boxes[i],
            Some(controls[i]),
            &self.config.optimizer,
        );
        // i < V (`id`); the check survived opt-level 3's inlining in the flight image.
        if let Some(c) = controls.get_mut(i) {
            *c = opt.x;
        }
    }

    pub(super) fn optimize_pairwise(
        &self,
        controls: &mut [Vector2<f32>; V],
        beta: f32,
        objective: &mut impl TeamObjective,
    ) {
        let (i, n) = (self.id(), self.n());
        let penalty = &self.config.penalty;
        let copies = &self.copies;
        let mut cache = TermCache::<V>::default();
        let f = |u: &[Vector2<f32>]| {
            let s = self.next_states(u);
            let x = positions::<V>(head(&s, n));
            let v = cache.pairwise_objective(objective, head(&x, n), i);
            let consensus = penalty.consensus(
                head(u, n),
                (0..n)
                    .filter(|&j| j != i)
                    .filter_map(|j| copies.get(j)?.as_ref().map(|c| head(c, n))),
            );
            v - (self.team_collision(&s) + consensus) / beta
        };
        maximize_blocks(
            f,
            head(&self.boxes, n),
            head_mut(&mut controls[..], n),
            &self.config.optimizer,
        );
    }
}

/// Memo of the MI terms of `V_p`: while one block of the team vector moves, the
/// terms not involving that vehicle keep their positions and are not recomputed.
struct TermCache<const V: usize> {
    single: Option<(Vector2<f32>, f32)>,
    pairs: [Option<PairTerm>; V],
}

/// A pair term's two positions and its value.
type PairTerm = (Vector2<f32>, Vector2<f32>, f32);

impl<const V: usize> Default for TermCache<V> {
    fn default() -> Self {
        Self {
            single: None,
            pairs: [None; V],
        }
    }
}

impl<const V: usize> TermCache<V> {
    /// `V_p^(i) = -(n - 2) I(z_i) + sum_{j != i} I(z_i, z_j)` (Eq. 21); the single MI
    /// for a team of one.
    fn pairwise_objective(
        &mut self,
        objective: &mut impl TeamObjective,
        x: &[Vector2<f32>],
        i: usize,
    ) -> f32 {
        let n = x.len();
        // Callers pass their own index in the team; NaN (never picked) otherwise.
        let Some(&own) = x.get(i) else {
            return f32::NAN;
        };
        let single = match self.single {
            Some((at, v)) if at == own => v,
            _ => {
                let v = objective.single(own);
                self.single = Some((own, v));
                v
            }
        };
        if n == 1 {
            return single;
        }
        let mut total = -((n - 2) as f32) * single;
        for (j, &other) in x.iter().enumerate().filter(|&(j, _)| j != i) {
            // x holds at most V positions, so every j has its slot.
            let slot = self.pairs.get_mut(j);
            total += match slot.as_deref().copied().flatten() {
                Some((a, b, v)) if a == own && b == other => v,
                _ => {
                    let v = objective.pair(own, other);
                    if let Some(slot) = slot {
                        *slot = Some((own, other, v));
                    }
                    v
                }
            };
        }
        total
    }
}
