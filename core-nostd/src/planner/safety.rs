//! The constraint the planner keeps and the repair that restores it.
//!
//! Eq. 25 constrains the next positions only, which bounded controls cannot keep
//! recursively feasible; the planner also keeps every pair's *stopping paths*
//! apart ([`Dynamics::step_separation`]), with both vehicles flying the plan or
//! either braking instead. A plan feasible in that sense leaves "everyone
//! brakes" feasible at the next step, which the repair falls back on.
//!
//! Invariant: the repair is deterministic (every vehicle acting on the same
//! proposal repairs it alike) and ends within `REPAIR_NODES` candidates.

use super::{head, head_mut, next_states, Planner, PlannerConfig};
use crate::mask::bit;
use crate::optimize::{maximize_blocks, OptimizerConfig};
use crate::penalty::CollisionPenalty;
use crate::vehicle::{Dynamics, Kinematics};
use nalgebra::Vector2;

/// Weight of the pull towards the agreed controls in the safety repair: small
/// against the penalty of a violation of eps (eps^2 = 2.5e-3 at eps = 0.05).
const REPAIR_PULL: f32 = 1e-4;
/// Grid points per axis of the repair's feasibility search.
const REPAIR_GRID: usize = 5;
/// Most candidates the repair's feasibility search tries (a few milliseconds on a
/// host, spent only when the round cap comes with the plan unsafe). 20 000 left 3
/// of 2000 crowded 4-vehicle cases unrepaired that a 5 x 5 grid can separate.
const REPAIR_NODES: usize = 100_000;

impl<const V: usize> Planner<V> {
    /// The team's next states under `controls`; a teammate presumed failed
    /// stays where it stands (for the plan: its disc, [`Self::presume_failed`]).
    pub(super) fn next_states(&self, controls: &[Vector2<f32>]) -> [Kinematics; V] {
        let mut s = next_states(&self.dynamics, head(&self.team, self.n()), controls);
        for (i, k) in s.iter_mut().enumerate() {
            if self.staleness.lost & bit(i) != 0 {
                *k = self.team[i];
            }
        }
        s
    }

    /// Teammate `i`, presumed failed, last heard in state `last`: if it lives,
    /// it flew plans only in steps with a plan in flight as far as this vehicle
    /// knows (`flights[i]`, `Planner::set_flights`), and none from now on: this
    /// vehicle's side holds the quorum ([`super::has_quorum`]), and two quorums
    /// share a vehicle, which holds one plan a step. So it brakes to rest. The plan keeps clear
    /// of the disc that holds all of that ([`Dynamics::stopping_disc`]): vehicle
    /// `i` stands still at its centre, its radius a margin on every separation
    /// with it. These constraints rank after those between vehicles known to fly
    /// ([`Safety::lost`]). A vehicle whose braking path already passes through
    /// the region the disc holds brakes ([`Self::pin_inside_discs`]).
    pub(super) fn presume_failed(&mut self, i: usize, last: &Kinematics) {
        let flights = self.flights.get(i).copied().unwrap_or(1);
        let (centre, radius) = self.dynamics.stopping_disc(last, flights);
        let rest = Kinematics {
            position: centre,
            velocity: Vector2::zeros(),
        };
        if let (Some(t), Some(b), Some(bx), Some(m)) = (
            self.team.get_mut(i),
            self.braked.get_mut(i),
            self.boxes.get_mut(i),
            self.margins.get_mut(i),
        ) {
            *t = rest;
            *b = rest;
            *bx = crate::vehicle::ControlBox {
                lo: Vector2::zeros(),
                hi: Vector2::zeros(),
            };
            *m = Some(radius);
        }
    }

    /// Pins to braking the box of every vehicle not presumed failed whose
    /// braking path already passes through a presumed-failed teammate's reach
    /// box (the box its disc holds, [`Dynamics::reach_box`], from its state last
    /// heard in `heard`). That teammate may stand anywhere in the box, at rest,
    /// so every move from inside it may approach it, and "flying out" of the
    /// disc may fly towards it. Braking is the least motion, and the one the
    /// previous step's plan checked. Call after the discs are set.
    pub(super) fn pin_inside_discs(&mut self, heard: &[Kinematics]) {
        let n = self.n().min(heard.len());
        let lost = self.staleness.lost;
        self.pinned = 0;
        for i in 0..n {
            if lost & bit(i) != 0 {
                continue;
            }
            let from = self.team[i];
            let inside = (0..n).any(|j| {
                let flights = self.flights.get(j).copied().unwrap_or(1);
                match heard.get(j) {
                    Some(last) if lost & bit(j) != 0 => {
                        let (lo, hi) = self.dynamics.reach_box(last, flights);
                        self.dynamics.braking_path_enters(&from, lo, hi)
                    }
                    _ => false,
                }
            });
            if inside {
                self.pin(i);
            }
        }
    }

    /// Pins vehicle `i`'s box to its braking control (which the box holds).
    pub(super) fn pin(&mut self, i: usize) {
        let (Some(k), Some(b)) = (self.team.get(i), self.boxes.get(i)) else {
            return;
        };
        let u = b.clamp(self.dynamics.braking_control(k));
        if let Some(b) = self.boxes.get_mut(i) {
            *b = crate::vehicle::ControlBox { lo: u, hi: u };
        }
        self.pinned |= bit(i);
    }

    /// Largest violation of Eq. 25 by a team solution, metres: d_min minus the
    /// smallest distance of any pair of next positions, or 0.
    pub fn violation(&self, controls: &[Vector2<f32>]) -> f32 {
        self.safety(controls).next
    }

    /// Largest violation of the constraint the planner enforces, metres: d_min
    /// minus the smallest stopping-path separation of any pair over the step and
    /// its stopping paths ([`Dynamics::step_separation`]), with both flying the
    /// plan or either braking instead, or 0. At least [`Self::violation`].
    pub fn stopping_violation(&self, controls: &[Vector2<f32>]) -> f32 {
        let s = self.safety(controls);
        s.stopping.max(s.lost)
    }

    /// The team's collision penalty ([`collision_penalty`]) when it moves to
    /// `next` (or brakes), presumed-failed teammates by their discs.
    pub(super) fn team_collision(&self, next: &[Kinematics; V]) -> f32 {
        let n = self.n();
        collision_penalty(
            &self.config.penalty,
            &self.dynamics,
            head(&self.team, n),
            head(next, n),
            head(&self.braked, n),
            head(&self.margins, n),
        )
    }

    pub(super) fn safety(&self, controls: &[Vector2<f32>]) -> Safety {
        let next = self.next_states(controls);
        Safety::of(
            &self.config,
            &self.dynamics,
            head(&self.team, self.n()),
            head(&next, self.n()),
            head(&self.braked, self.n()),
            head(&self.margins, self.n()),
            self.pinned,
        )
    }

    /// Safety repair when the round cap is reached with the plan still violating
    /// the stopping-path constraint by more than eps: block-coordinate descent on the
    /// team collision penalty alone, plus a small pull towards the agreed controls
    /// so vehicles in no conflict keep their plan; if that still violates, a bounded
    /// grid search for a plan whose stopping paths are feasible, then for one whose
    /// next positions are; last, everyone braking. The safest of these is kept
    /// ([`Safety::key`]). Deterministic, so every vehicle that acts on the same
    /// proposal repairs it the same way.
    pub(super) fn repair(&self, controls: &mut [Vector2<f32>; V]) {
        let n = self.n();
        let agreed = *controls;
        let eps = self.config.eps;
        let keep = |c: &[Vector2<f32>; V], best: &mut [Vector2<f32>; V]| {
            if self.safety(head(c, n)).key(eps) < self.safety(head(&best[..], n)).key(eps) {
                *best = *c;
            }
        };
        let mut trial = agreed;
        let budget = OptimizerConfig {
            max_evals: self.config.optimizer.max_evals.max(64).saturating_mul(n),
            sweeps: self.config.optimizer.sweeps.max(2),
            ..self.config.optimizer
        };
        maximize_blocks(
            |u| {
                let s = self.next_states(u);
                let pull: f32 = u
                    .iter()
                    .zip(&agreed)
                    .map(|(a, b)| (a - b).norm_squared())
                    .sum();
                -self.team_collision(&s) - REPAIR_PULL * pull
            },
            head(&self.boxes, n),
            head_mut(&mut trial, n),
            &budget,
        );
        keep(&trial, controls);
        // Descent can jam when two vehicles must move at once: search the grid of
        // each box, nearest to the plan first, for a feasible plan.
        for stopping in [true, false] {
            if self.safety(head(&controls[..], n)).key(eps) <= Safety::FEASIBLE {
                break;
            }
            let mut chosen = *controls;
            let mut s = [Kinematics::default(); V];
            let mut nodes = 0usize;
            if self.feasible_search(0, &agreed, stopping, &mut chosen, &mut s, &mut nodes) {
                keep(&chosen, controls);
            }
        }
        // Everyone braking continues the stopping paths the previous step's plan kept
        // apart, so it is feasible whenever that plan was.
        let mut brake = *controls;
        for ((u, b), k) in brake.iter_mut().zip(head(&self.boxes, n)).zip(&self.team) {
            *u = b.clamp(self.dynamics.braking_control(k));
        }
        keep(&brake, controls);
    }

    /// Depth-first search for controls, vehicle by vehicle, keeping every pair's
    /// stopping paths (if `stopping`, else next positions) at least d_min apart;
    /// candidates per vehicle are its agreed control, its braking control, then the
    /// points of a `REPAIR_GRID`-square grid over its box, nearest to the agreed
    /// control first. At most `REPAIR_NODES` candidates are tried in all, so the
    /// search always ends.
    fn feasible_search(
        &self,
        i: usize,
        agreed: &[Vector2<f32>; V],
        stopping: bool,
        chosen: &mut [Vector2<f32>; V],
        s: &mut [Kinematics; V],
        nodes: &mut usize,
    ) -> bool {
        // `>=`, not `==`: the same for the calls made (0, 1, ..., n), and it keeps
        // `i` visibly inside the arrays.
        if i >= self.n() {
            return true;
        }
        let bx = &self.boxes[i];
        let mut cands = [Vector2::zeros(); REPAIR_GRID * REPAIR_GRID + 2];
        cands[0] = agreed[i];
        cands[1] = bx.clamp(self.dynamics.braking_control(&self.team[i]));
        for a in 0..REPAIR_GRID {
            for b in 0..REPAIR_GRID {
                let t = |k: usize| k as f32 / (REPAIR_GRID - 1) as f32;
                // Clamped: lo + (hi - lo) can round one step past hi.
                cands[2 + a * REPAIR_GRID + b] = bx.clamp(Vector2::new(
                    bx.lo[0] + (bx.hi[0] - bx.lo[0]) * t(a),
                    bx.lo[1] + (bx.hi[1] - bx.lo[1]) * t(b),
                ));
            }
        }
        let target = agreed[i];
        cands[2..].sort_unstable_by(|p, q| {
            let (dp, dq) = ((p - target).norm_squared(), (q - target).norm_squared());
            dp.total_cmp(&dq)
        });
        let d_min = self.config.penalty.d_min();
        for (m, &c) in cands.iter().enumerate() {
            // A zero-width box (pinned, or presumed failed) repeats one
            // candidate: its subtree is searched once.
            if cands.get(..m).is_some_and(|earlier| earlier.contains(&c)) {
                continue;
            }
            *nodes += 1;
            if *nodes > REPAIR_NODES {
                return false;
            }
            let (from_i, brake_i, margin_i) = (&self.team[i], &self.braked[i], self.margins[i]);
            let si = if self.staleness.lost & bit(i) != 0 {
                *from_i
            } else {
                self.dynamics.step(from_i, c)
            };
            let apart = |(j, sj): (usize, &Kinematics)| {
                let d = if stopping {
                    let me = Move {
                        from: from_i,
                        to: &si,
                        brake: brake_i,
                        margin: margin_i,
                    };
                    // j < i < n: always there.
                    let (Some(from_j), Some(brake_j), Some(&margin_j)) =
                        (self.team.get(j), self.braked.get(j), self.margins.get(j))
                    else {
                        return false;
                    };
                    let them = Move {
                        from: from_j,
                        to: sj,
                        brake: brake_j,
                        margin: margin_j,
                    };
                    if margin_i.is_some() || margin_j.is_some() {
                        return true;
                    }
                    stopping_separation(&self.dynamics, me, them)
                } else {
                    let margin_j = self.margins.get(j).copied().flatten();
                    if margin_i.is_some() || margin_j.is_some() {
                        return true;
                    }
                    next_separation(&si, margin_i, sj, margin_j)
                };
                d >= d_min
            };
            if s[..i].iter().enumerate().all(apart) {
                chosen[i] = c;
                s[i] = si;
                if self.feasible_search(i + 1, agreed, stopping, chosen, s, nodes) {
                    return true;
                }
            }
        }
        false
    }
}

/// One vehicle's move over a step: from its state, to its planned next state, or
/// to its braked one instead. A teammate presumed failed stands still, and its
/// `margin` is the radius of the disc it stands for
/// ([`Planner::presume_failed`]).
#[derive(Clone, Copy)]
pub(super) struct Move<'a> {
    pub(super) from: &'a Kinematics,
    pub(super) to: &'a Kinematics,
    pub(super) brake: &'a Kinematics,
    pub(super) margin: Option<f32>,
}

/// Separation less the margins of presumed-failed vehicles; two of those are
/// nothing the plan can change, so they count as apart.
fn less_margins(d: f32, a: Option<f32>, b: Option<f32>) -> f32 {
    match (a, b) {
        (Some(_), Some(_)) => f32::INFINITY,
        (Some(m), None) | (None, Some(m)) => d - m,
        (None, None) => d,
    }
}

/// The distance of two next states, less the margins.
fn next_separation(a: &Kinematics, ma: Option<f32>, b: &Kinematics, mb: Option<f32>) -> f32 {
    less_margins((a.position - b.position).norm(), ma, mb)
}

impl<'a> Move<'a> {
    /// Vehicle `i`'s move in a team moving from `from` to `to` (or `brake`).
    /// `None` if a slice lacks entry `i` (never, for the equally long team slices
    /// callers pass with `i` inside them).
    pub(super) fn of(
        from: &'a [Kinematics],
        to: &'a [Kinematics],
        brake: &'a [Kinematics],
        margins: &[Option<f32>],
        i: usize,
    ) -> Option<Self> {
        Some(Self {
            from: from.get(i)?,
            to: to.get(i)?,
            brake: brake.get(i)?,
            margin: margins.get(i).copied().flatten(),
        })
    }
}

/// The stopping-path separation of a pair ([`Dynamics::step_separation`]) when
/// both fly the plan, or either brakes instead: the smallest of the three. Both
/// braking is the previous plan's stopping path, kept by that plan.
fn stopping_separation(dynamics: &Dynamics, a: Move<'_>, b: Move<'_>) -> f32 {
    if a.margin.is_some() && b.margin.is_some() {
        return f32::INFINITY;
    }
    let sep = |x: &Kinematics, y: &Kinematics| dynamics.step_separation(a.from, x, b.from, y);
    let d = sep(a.to, b.to)
        .min(sep(a.to, b.brake))
        .min(sep(a.brake, b.to));
    less_margins(d, a.margin, b.margin)
}

/// Eqs. 24-25 for one pair of moves, on both separations the planner keeps: the
/// next positions' (the paper's) and the stopping paths' ([`stopping_separation`],
/// which is never larger). The first term keeps the next step safe even where the
/// stronger constraint cannot be met.
pub(super) fn pair_penalty(
    p: &CollisionPenalty,
    dynamics: &Dynamics,
    a: Move<'_>,
    b: Move<'_>,
) -> f32 {
    p.of_separation(next_separation(a.to, a.margin, b.to, b.margin))
        + p.of_separation(stopping_separation(dynamics, a, b))
}

/// The three per-vehicle slices of a team's move cut to their common length
/// (callers pass them equally long, so this changes nothing; it lets the optimizer
/// see every `Move::of` in bounds).
fn same_len<'a>(
    from: &'a [Kinematics],
    states: &'a [Kinematics],
    brake: &'a [Kinematics],
) -> (&'a [Kinematics], &'a [Kinematics], &'a [Kinematics]) {
    let n = states.len().min(from.len()).min(brake.len());
    (head(from, n), head(states, n), head(brake, n))
}

/// [`pair_penalty`] summed over every pair of the team moving from `from` to
/// `states` (or `brake`).
pub(super) fn collision_penalty(
    p: &CollisionPenalty,
    dynamics: &Dynamics,
    from: &[Kinematics],
    states: &[Kinematics],
    brake: &[Kinematics],
    margins: &[Option<f32>],
) -> f32 {
    let (from, states, brake) = same_len(from, states, brake);
    let mut total = 0.0;
    for i in 0..states.len() {
        for k in i + 1..states.len() {
            if let (Some(a), Some(b)) = (
                Move::of(from, states, brake, margins, i),
                Move::of(from, states, brake, margins, k),
            ) {
                total += pair_penalty(p, dynamics, a, b);
            }
        }
    }
    total
}

/// The constraint violations of a team's next states, metres.
#[derive(Debug, Clone, Copy)]
pub(super) struct Safety {
    /// Eq. 25 on the next positions, among vehicles not presumed failed.
    pub(super) next: f32,
    /// Eq. 25 on the stopping paths (>= `next`), among them.
    pub(super) stopping: f32,
    /// Both, against the discs of presumed-failed teammates: kept after the
    /// others, which bind vehicles known to fly.
    pub(super) lost: f32,
}

impl Safety {
    /// The key of a plan that meets both constraints within eps.
    const FEASIBLE: (bool, bool, bool, u32) = (false, false, false, 0);

    /// The violations of the team moving from `from` to `states` (or `brake`).
    /// A vehicle in `pinned` (bit per id) brakes whatever the plan, so its
    /// pairs with presumed-failed teammates are nothing a plan can change, and
    /// count as apart: else no plan would ever meet the constraint.
    pub(super) fn of(
        config: &PlannerConfig,
        dynamics: &Dynamics,
        from: &[Kinematics],
        states: &[Kinematics],
        brake: &[Kinematics],
        margins: &[Option<f32>],
        pinned: u32,
    ) -> Self {
        let (mut next, mut stopping, mut lost) = (0.0f32, 0.0f32, 0.0f32);
        let violation = |d: f32| config.penalty.violation(d);
        let (from, states, brake) = same_len(from, states, brake);
        for i in 0..states.len() {
            for k in i + 1..states.len() {
                if let (Some(a), Some(b)) = (
                    Move::of(from, states, brake, margins, i),
                    Move::of(from, states, brake, margins, k),
                ) {
                    let fixed =
                        |m: Option<f32>, other: usize| m.is_some() && pinned & bit(other) != 0;
                    if fixed(a.margin, k) || fixed(b.margin, i) {
                        continue;
                    }
                    let n = violation(next_separation(a.to, a.margin, b.to, b.margin));
                    let s = violation(stopping_separation(dynamics, a, b));
                    if a.margin.is_some() || b.margin.is_some() {
                        lost = lost.max(n).max(s);
                    } else {
                        next = next.max(n);
                        stopping = stopping.max(s);
                    }
                }
            }
        }
        Self {
            next,
            stopping,
            lost,
        }
    }

    /// Ordering of plans by safety, smaller is safer: meeting the stopping-path
    /// constraint first, then the next step's, then the smaller violation of the
    /// first one missed (the bits of a non-negative f32 order like its value).
    pub(super) fn key(&self, eps: f32) -> (bool, bool, bool, u32) {
        let (stop, next, lost) = (self.stopping > eps, self.next > eps, self.lost > eps);
        let by = if next {
            self.next.to_bits()
        } else if stop {
            self.stopping.to_bits()
        } else if lost {
            self.lost.to_bits()
        } else {
            0
        };
        (stop, next, lost, by)
    }
}
