//! Vehicle dynamics: a planar double integrator with control and velocity bounds
//! (paper Eq. 30, Sec. VI), and the feasible control box.
//!
//! **Why not Eq. 30 as written.** Read literally, `x_{t+1} = x_t + v_t` and
//! `v_{t+1} = v_t + u_t`: the next position does not depend on `u_t`, so the MI of
//! the next measurement could not depend on the control and a one-step objective
//! would have nothing to optimize. We use the semi-implicit form
//!
//! `v_{t+1} = clamp(v_t + u_t dt, -v_max, v_max)`, `x_{t+1} = x_t + v_{t+1} dt`
//!
//! per axis, with `|u| <= u_max` per axis; with dt = 1 it is Eq. 30 with the velocity
//! update applied first.
//!
//! **Staying in the field.** The control box is shrunk, per axis, to the controls
//! after which the vehicle can still brake to rest inside the field at full
//! deceleration: `x' + B(v') <= hi` and `x' - B(-v') >= lo`, with `B` the discrete
//! braking distance. Since full braking stays in the next step's box, a vehicle that
//! starts at rest inside the field never leaves it. If no control satisfies both
//! walls (a field narrower than a braking distance), the box collapses to the
//! control closest to doing so.
//!
//! Invariants: the box is finite and `lo <= hi`; every control in it respects
//! `|u| <= u_max` and keeps `|v'| <= v_max` for a valid state.

use crate::filter::Domain;
use crate::math;

/// Most braking steps a vehicle may need to stop, `v_max / (u_max dt)` (the
/// paper's limits need 4); [`Dynamics::new`] refuses limits beyond.
pub const MAX_STOPPING_STEPS: usize = 64;
use core::fmt;
use nalgebra::Vector2;

/// Why dynamics or a state were rejected.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub enum VehicleError {
    /// dt, u_max, v_max must be finite and > 0, and a vehicle must stop within
    /// [`MAX_STOPPING_STEPS`] steps (`v_max <= 64 u_max dt`).
    InvalidLimits,
    /// Position outside the field, speed above v_max, or non-finite values.
    InvalidState,
}

impl fmt::Display for VehicleError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Self::InvalidLimits => {
                f.write_str("dt, u_max and v_max must be finite and > 0, with v_max <= 64 u_max dt")
            }
            Self::InvalidState => {
                f.write_str("vehicle state must be finite, inside the field, with |v| <= v_max")
            }
        }
    }
}

impl core::error::Error for VehicleError {}

/// Position and velocity of one vehicle.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Kinematics {
    /// Position, metres.
    pub position: Vector2<f32>,
    /// Velocity, metres per second.
    pub velocity: Vector2<f32>,
}

/// An axis-aligned box of controls, `lo <= hi` per axis.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ControlBox {
    /// Lower corner.
    pub lo: Vector2<f32>,
    /// Upper corner.
    pub hi: Vector2<f32>,
}

impl ControlBox {
    /// The point of the box nearest to `u` (NaN components go to the box centre).
    pub fn clamp(&self, u: Vector2<f32>) -> Vector2<f32> {
        let center = self.center();
        Vector2::from_fn(|a, _| {
            if u[a].is_nan() {
                center[a]
            } else {
                math::clamp(u[a], self.lo[a], self.hi[a])
            }
        })
    }

    /// Whether `u` lies in the box.
    pub fn contains(&self, u: &Vector2<f32>) -> bool {
        (0..2).all(|a| u[a] >= self.lo[a] && u[a] <= self.hi[a])
    }

    /// Box centre (halves first where `lo + hi` overflows f32).
    pub fn center(&self) -> Vector2<f32> {
        Vector2::from_fn(|a, _| {
            let c = 0.5 * (self.lo[a] + self.hi[a]);
            if c.is_finite() {
                c
            } else {
                0.5 * self.lo[a] + 0.5 * self.hi[a]
            }
        })
    }
}

/// Double-integrator dynamics with bounds, inside a rectangular field.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Dynamics {
    dt: f32,
    u_max: f32,
    v_max: f32,
    field: Domain<2>,
}

impl Dynamics {
    /// Zeros, held only by an agent not yet built (`Agent::empty`), which refuses
    /// every call that would read it.
    pub(crate) const fn unset() -> Self {
        Self {
            dt: 0.0,
            u_max: 0.0,
            v_max: 0.0,
            field: Domain::unset(),
        }
    }

    /// Dynamics with time step `dt`, per-axis bounds `u_max`, `v_max`, in `field`.
    pub fn new(dt: f32, u_max: f32, v_max: f32, field: Domain<2>) -> Result<Self, VehicleError> {
        let ok = |x: f32| x.is_finite() && x > 0.0;
        // Stopping paths are simulated step by step: keep them bounded.
        let stops = v_max / (u_max * dt) <= MAX_STOPPING_STEPS as f32;
        if ok(dt) && ok(u_max) && ok(v_max) && ok(u_max * dt) && stops {
            Ok(Self {
                dt,
                u_max,
                v_max,
                field,
            })
        } else {
            Err(VehicleError::InvalidLimits)
        }
    }

    /// Time step.
    pub fn dt(&self) -> f32 {
        self.dt
    }

    /// Per-axis control bound.
    pub fn u_max(&self) -> f32 {
        self.u_max
    }

    /// Per-axis speed bound.
    pub fn v_max(&self) -> f32 {
        self.v_max
    }

    /// The field.
    pub fn field(&self) -> &Domain<2> {
        &self.field
    }

    /// `Ok` if `k` is finite, inside the field and within the speed bound.
    pub fn check(&self, k: &Kinematics) -> Result<(), VehicleError> {
        let p = k.position;
        let inside = (0..2).all(|a| p[a] >= self.field.lo()[a] && p[a] <= self.field.hi()[a]);
        let slow = k
            .velocity
            .iter()
            .all(|v| v.is_finite() && v.abs() <= self.v_max);
        if inside && slow {
            Ok(())
        } else {
            Err(VehicleError::InvalidState)
        }
    }

    /// Distance covered while braking from speed `s >= 0` at full deceleration, one
    /// semi-implicit step at a time: `dt * sum_{k >= 1} max(0, s - k u_max dt)`.
    fn braking_distance(&self, s: f32) -> f32 {
        if !(s > 0.0) {
            return 0.0;
        }
        let a = self.u_max * self.dt;
        let k = (crate::math::ceil(s / a) - 1.0).max(0.0);
        self.dt * (k * s - a * k * (k + 1.0) * 0.5)
    }

    /// The feasible control box for a vehicle in state `k` (see the module docs).
    pub fn control_box(&self, k: &Kinematics) -> ControlBox {
        let mut lo = Vector2::zeros();
        let mut hi = Vector2::zeros();
        for a in 0..2 {
            let (l, h) = self.axis_box(
                k.position[a],
                k.velocity[a],
                self.field.lo()[a],
                self.field.hi()[a],
            );
            lo[a] = l;
            hi[a] = h;
        }
        ControlBox { lo, hi }
    }

    fn axis_box(&self, x: f32, v: f32, wall_lo: f32, wall_hi: f32) -> (f32, f32) {
        let (dt, vm) = (self.dt, self.v_max);
        let v = if v.is_finite() {
            math::clamp(v, -vm, vm)
        } else {
            0.0
        };
        let x = if x.is_finite() {
            math::clamp(x, wall_lo, wall_hi)
        } else {
            0.5 * (wall_lo + wall_hi)
        };
        let a = (-self.u_max).max((-vm - v) / dt);
        let b = self.u_max.min((vm - v) / dt).max(a);
        // Furthest points reachable after braking, as functions of u; both increase with u.
        let reach_hi = |u: f32| {
            let v1 = v + u * dt;
            x + v1 * dt + self.braking_distance(v1)
        };
        let reach_lo = |u: f32| {
            let v1 = v + u * dt;
            x + v1 * dt - self.braking_distance(-v1)
        };
        // Largest u with reach_hi(u) <= wall_hi, smallest u with reach_lo(u) >= wall_lo.
        let u_hi = bisect(a, b, |u| reach_hi(u) <= wall_hi, true);
        let u_lo = bisect(a, b, |u| reach_lo(u) >= wall_lo, false);
        if u_lo <= u_hi {
            (u_lo, u_hi)
        } else {
            let m = math::clamp(0.5 * (u_lo + u_hi), a, b);
            (m, m)
        }
    }

    /// A disc (centre, radius) holding every position a vehicle in state `k` can
    /// occupy if it flies any feasible controls for `flights` steps (at least
    /// one) and then brakes to rest and stays: where a teammate last heard in
    /// state `k` can be, if it flew plans for at most that many steps since.
    ///
    /// Per axis, position and velocity only grow with every past control, so
    /// every such path lies between the paths of full acceleration one way and
    /// the other (walls ignored, which only widens them), each followed by
    /// braking; those paths are monotone but for a first reversal, so their ends
    /// and the start bound them. The disc holds that box, cut to the field.
    pub fn stopping_disc(&self, k: &Kinematics, flights: u32) -> (Vector2<f32>, f32) {
        let (lo, hi) = self.reach_box(k, flights);
        ((lo + hi) * 0.5, (hi - lo).norm() * 0.5)
    }

    /// The box (lower and upper corners) that [`Self::stopping_disc`] holds:
    /// per axis, every position reachable by flying `flights` steps (at least
    /// one) and braking to rest, cut to the field.
    pub fn reach_box(&self, k: &Kinematics, flights: u32) -> (Vector2<f32>, Vector2<f32>) {
        let steps = flights.clamp(1, 64);
        let a = self.u_max * self.dt;
        let mut lo = Vector2::zeros();
        let mut hi = Vector2::zeros();
        for axis in 0..2 {
            let rest = |sign: f32| {
                let (mut x, mut v) = (k.position[axis], k.velocity[axis]);
                for _ in 0..steps {
                    v = math::clamp(v + sign * a, -self.v_max, self.v_max);
                    x += v * self.dt;
                }
                let brake = self.braking_distance(v.abs());
                x + if v < 0.0 { -brake } else { brake }
            };
            let (field_lo, field_hi) = (self.field.lo()[axis], self.field.hi()[axis]);
            let x0 = k.position[axis];
            lo[axis] = math::clamp(x0.min(rest(-1.0)), field_lo, field_hi);
            hi[axis] = math::clamp(x0.max(rest(1.0)), field_lo, field_hi);
        }
        (lo, hi)
    }

    /// Steps of full braking that bring any speed up to `v_max` to rest
    /// (`new` keeps this within `MAX_STOPPING_STEPS`).
    fn stopping_steps(&self) -> usize {
        crate::math::ceil_to_usize(self.v_max / (self.u_max * self.dt)).min(MAX_STOPPING_STEPS)
    }

    /// Velocity `v` after one step of full braking, per axis down to rest.
    #[inline]
    fn braked_velocity(&self, v: Vector2<f32>) -> Vector2<f32> {
        let a_max = self.u_max * self.dt;
        v - v.map(|c| math::clamp(c, -a_max, a_max))
    }

    /// Whether a vehicle in state `k`, braking from now on, passes through the
    /// closed box `lo..=hi` (at its start, or on any segment of its path to
    /// rest); true for non-finite input.
    pub fn braking_path_enters(&self, k: &Kinematics, lo: Vector2<f32>, hi: Vector2<f32>) -> bool {
        let (mut p, mut v) = (k.position, k.velocity);
        if segment_meets_box(p, p, lo, hi) {
            return true;
        }
        for _ in 0..self.stopping_steps() {
            if v == Vector2::zeros() {
                break;
            }
            v = self.braked_velocity(v);
            let q = p + v * self.dt;
            if segment_meets_box(p, q, lo, hi) {
                return true;
            }
            p = q;
        }
        false
    }

    /// Next state under control `u`, first clamped into the feasible box (NaN
    /// components become the box centre).
    pub fn step(&self, k: &Kinematics, u: Vector2<f32>) -> Kinematics {
        let u = self.control_box(k).clamp(u);
        let velocity = (k.velocity + u * self.dt).map(|v| math::clamp(v, -self.v_max, self.v_max));
        let position = k.position + velocity * self.dt;
        // The box keeps the vehicle inside; the clamp only absorbs f32 rounding at a wall.
        let (lo, hi) = (self.field.lo(), self.field.hi());
        let position = Vector2::new(
            math::clamp(position[0], lo[0], hi[0]),
            math::clamp(position[1], lo[1], hi[1]),
        );
        Kinematics { position, velocity }
    }

    /// The braking control in state `k`: per axis, the velocity's opposite clamped
    /// to `u_max` (full deceleration, then the exact stop). It lies in the feasible
    /// box of every valid state, since the box is built around braking.
    pub fn braking_control(&self, k: &Kinematics) -> Vector2<f32> {
        let a = self.u_max * self.dt;
        k.velocity.map(|v| math::clamp(-v, -a, a) / self.dt)
    }

    /// Smallest distance between two vehicles in states `a` and `b` while both
    /// brake at full deceleration to rest, the states themselves included. Within a
    /// step each moves in a straight line at its new velocity, so the closest
    /// approach on every step's segment counts, not only at the step instants
    /// (vehicles cannot pass through each other between samples).
    ///
    /// With [`Self::step_separation`] this is the separation the planner constrains. The paper's constraint on the
    /// next positions alone is not recursively feasible with bounded controls: two
    /// vehicles closing at speed (or one pushed towards the other by the braking a
    /// wall demands) can reach a state from which every control pair ends closer than
    /// d_min. If every pair's stopping paths keep d_min, "everyone brakes" keeps it
    /// at the next step too (it continues those very paths), so a feasible plan
    /// always exists. Braking takes at most `ceil(v_max / (u_max dt))` steps.
    pub fn stopping_separation(&self, a: &Kinematics, b: &Kinematics) -> f32 {
        let steps = self.stopping_steps();
        let brake = |v| self.braked_velocity(v);
        let (mut pa, mut va, mut pb, mut vb) = (a.position, a.velocity, b.position, b.velocity);
        let mut closest = (pa - pb).norm();
        for _ in 0..steps {
            if va == Vector2::zeros() && vb == Vector2::zeros() {
                break;
            }
            va = brake(va);
            vb = brake(vb);
            let (qa, qb) = (pa + va * self.dt, pb + vb * self.dt);
            closest = closest.min(segment_separation(pa, qa, pb, qb));
            (pa, pb) = (qa, qb);
        }
        closest
    }

    /// Smallest distance between two vehicles over one step, from positions
    /// `from_a`, `from_b` to the next states `a`, `b`, then over their stopping
    /// paths ([`Self::stopping_separation`]).
    pub fn step_separation(
        &self,
        from_a: &Kinematics,
        a: &Kinematics,
        from_b: &Kinematics,
        b: &Kinematics,
    ) -> f32 {
        segment_separation(from_a.position, a.position, from_b.position, b.position)
            .min(self.stopping_separation(a, b))
    }

    /// Next position under `u` (clamped into the box): what the planner scores.
    pub fn next_position(&self, k: &Kinematics, u: Vector2<f32>) -> Vector2<f32> {
        self.step(k, u).position
    }
}

/// Smallest distance between two points moving at constant velocities over the same
/// interval, one from `a0` to `a1`, the other from `b0` to `b1` (NaN for NaN input).
pub fn segment_separation(
    a0: Vector2<f32>,
    a1: Vector2<f32>,
    b0: Vector2<f32>,
    b1: Vector2<f32>,
) -> f32 {
    let r0 = a0 - b0;
    let d = (a1 - b1) - r0;
    let dd = d.norm_squared();
    let s = if dd > 0.0 {
        (-r0.dot(&d) / dd).clamp(0.0, 1.0)
    } else {
        0.0
    };
    (r0 + d * s).norm()
}

/// Whether the segment from `a` to `b` meets the closed box `lo..=hi`
/// (slab clipping). Any NaN or infinite input meets: the answer that makes a
/// caller keep clear.
fn segment_meets_box(a: Vector2<f32>, b: Vector2<f32>, lo: Vector2<f32>, hi: Vector2<f32>) -> bool {
    if [a, b, lo, hi]
        .iter()
        .any(|p| !(p[0].is_finite() && p[1].is_finite()))
    {
        return true;
    }
    let (mut t0, mut t1) = (0.0f32, 1.0f32);
    for axis in 0..2 {
        let (x, d) = (a[axis], b[axis] - a[axis]);
        if d == 0.0 {
            if !(x >= lo[axis] && x <= hi[axis]) {
                return false;
            }
        } else {
            let (u, w) = ((lo[axis] - x) / d, (hi[axis] - x) / d);
            let (u, w) = if u <= w { (u, w) } else { (w, u) };
            t0 = t0.max(u);
            t1 = t1.min(w);
            if !(t0 <= t1) {
                return false;
            }
        }
    }
    true
}

/// On [a, b], the boundary of the set where `ok` holds, for `ok` monotone: if
/// `upper`, the largest u with `ok(u)` (ok true at low u); otherwise the smallest u
/// with `ok(u)` (ok true at high u). Falls back to the end nearest to ok.
fn bisect(a: f32, b: f32, ok: impl Fn(f32) -> bool, upper: bool) -> f32 {
    let (good_end, bad_end) = if upper { (a, b) } else { (b, a) };
    if ok(bad_end) {
        return bad_end;
    }
    if !ok(good_end) {
        return good_end;
    }
    let (mut g, mut w) = (good_end, bad_end);
    for _ in 0..32 {
        let m = 0.5 * (g + w);
        if ok(m) {
            g = m;
        } else {
            w = m;
        }
    }
    g
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::rng::Rng;

    fn paper() -> Dynamics {
        Dynamics::new(
            1.0,
            1.0,
            4.0,
            Domain::new([0.0, 0.0], [40.0, 40.0]).unwrap(),
        )
        .unwrap()
    }

    #[test]
    fn rejects_bad_limits() {
        let f = Domain::new([0.0, 0.0], [40.0, 40.0]).unwrap();
        for (dt, u, v) in [
            (0.0, 1.0, 1.0),
            (1.0, -1.0, 1.0),
            (1.0, 1.0, f32::NAN),
            (f32::INFINITY, 1.0, 1.0),
        ] {
            assert_eq!(Dynamics::new(dt, u, v, f), Err(VehicleError::InvalidLimits));
        }
    }

    /// A valid state reached by flying random boxed controls from rest.
    fn reachable(d: &Dynamics, rng: &mut Rng) -> Kinematics {
        let mut k = Kinematics {
            position: Vector2::new(rng.uniform_in(0.0, 40.0), rng.uniform_in(0.0, 40.0)),
            velocity: Vector2::zeros(),
        };
        for _ in 0..rng.uniform_in(0.0, 12.0) as usize {
            let u = Vector2::new(rng.uniform_in(-1.0, 1.0), rng.uniform_in(-1.0, 1.0));
            k = d.step(&k, u);
        }
        k
    }

    #[test]
    fn braking_is_always_in_the_box_and_its_path_is_what_step_flies() {
        let d = paper();
        let mut rng = Rng::new(9);
        for _ in 0..2000 {
            let (a, b) = (reachable(&d, &mut rng), reachable(&d, &mut rng));
            let u = d.braking_control(&a);
            assert!(
                d.control_box(&a).contains(&u),
                "{a:?}: braking {u:?} outside the box"
            );
            // Flying the braking controls with `step` visits the stopping path, so
            // its closest approach to a resting vehicle (densely sampled between the
            // steps, where each moves in a straight line) is what stopping_separation
            // says.
            let rest = Kinematics {
                velocity: Vector2::zeros(),
                ..b
            };
            let (mut k, mut closest) = (a, (a.position - rest.position).norm());
            for _ in 0..8 {
                let next = d.step(&k, d.braking_control(&k));
                for t in 1..=200 {
                    let p = k.position + (next.position - k.position) * (t as f32 / 200.0);
                    closest = closest.min((p - rest.position).norm());
                }
                k = next;
            }
            assert_eq!(k.velocity, Vector2::zeros(), "{a:?} did not stop");
            let s = d.stopping_separation(&a, &rest);
            assert!(
                s <= closest + 1e-4 && s >= closest - 0.05,
                "{a:?}: {s} vs flown {closest}"
            );
            assert!(d.stopping_separation(&a, &b) <= (a.position - b.position).norm());
        }
    }

    #[test]
    fn stopping_separation_sees_a_closing_pair_that_the_next_step_misses() {
        let d = paper();
        // The state of a mission that ended 1.67 m apart: vehicle 0 gains 1 m/s on
        // vehicle 1, which the wall at x = 40 must slow down.
        let a = Kinematics {
            position: Vector2::new(34.75, 12.0),
            velocity: Vector2::new(3.75, 4.0),
        };
        let b = Kinematics {
            position: Vector2::new(36.75, 12.0),
            velocity: Vector2::new(2.75, 4.0),
        };
        assert_eq!((a.position - b.position).norm(), 2.0);
        assert!(d.stopping_separation(&a, &b) < 1.9);
        let at_rest = |k: Kinematics| Kinematics {
            velocity: Vector2::zeros(),
            ..k
        };
        assert_eq!(d.stopping_separation(&at_rest(a), &at_rest(b)), 2.0);
    }

    #[test]
    fn segments_catch_vehicles_that_pass_through_each_other_between_steps() {
        let d = paper();
        let o = Vector2::zeros();
        // Head-on along x: 1.5 m apart, then 1.5 m apart on the other side.
        let (a0, a1) = (Vector2::new(-1.5, 0.0), Vector2::new(1.5, 0.0));
        assert_eq!(segment_separation(a0, a1, o, o), 0.0);
        // Parallel motion keeps its distance; a stationary pair too.
        let dy = Vector2::new(0.0, 2.0);
        assert_eq!(segment_separation(a0, a1, a0 + dy, a1 + dy), 2.0);
        assert_eq!(segment_separation(o, o, dy, dy), 2.0);
        // Closing at 8 m/s from 3 m apart: the braking samples 3, 3, 7, 9 hide the
        // crossing in the first braking step.
        let a = Kinematics {
            position: Vector2::new(10.0, 20.0),
            velocity: Vector2::new(4.0, 0.0),
        };
        let b = Kinematics {
            position: Vector2::new(13.0, 20.0),
            velocity: Vector2::new(-4.0, 0.0),
        };
        assert!(d.stopping_separation(&a, &b) < 0.5);
        assert!(segment_separation(o, o, Vector2::new(f32::NAN, 0.0), o).is_nan());
    }

    #[test]
    fn limits_that_need_too_many_braking_steps_are_refused() {
        let f = Domain::new([0.0, 0.0], [40.0, 40.0]).unwrap();
        assert!(Dynamics::new(1.0, 1.0, 64.0, f).is_ok());
        assert_eq!(
            Dynamics::new(0.05, 1.0, 4.0, f),
            Err(VehicleError::InvalidLimits)
        );
    }

    #[test]
    fn a_braking_path_enters_a_box_where_its_samples_do() {
        let d = paper();
        let mut rng = Rng::new(29);
        let (mut entered, mut missed) = (0, 0);
        for _ in 0..2000 {
            let k = reachable(&d, &mut rng);
            let c = k.position + Vector2::new(rng.uniform_in(-6.0, 6.0), rng.uniform_in(-6.0, 6.0));
            let h = Vector2::new(rng.uniform_in(0.0, 4.0), rng.uniform_in(0.0, 4.0));
            let (lo, hi) = (c - h, c + h);
            let enters = d.braking_path_enters(&k, lo, hi);
            // Dense samples of the straight segments between braking steps.
            let mut sampled = false;
            let mut s = k;
            for _ in 0..MAX_STOPPING_STEPS + 1 {
                let t = d.step(&s, d.braking_control(&s));
                for q in 0..=64 {
                    let p = s.position + (t.position - s.position) * (q as f32 / 64.0);
                    sampled |= (0..2).all(|a| p[a] >= lo[a] && p[a] <= hi[a]);
                }
                s = t;
            }
            // Sampling can only miss a corner graze, never invent an entry.
            if sampled {
                assert!(enters, "{k:?} {lo:?} {hi:?}");
            }
            entered += usize::from(enters);
            missed += usize::from(enters && !sampled);
        }
        assert!(entered > 100, "{entered} entries");
        assert!(missed <= entered / 50, "{missed} of {entered} not sampled");
        let at = |x: f32, vx: f32| Kinematics {
            position: Vector2::new(x, 10.0),
            velocity: Vector2::new(vx, 0.0),
        };
        let (lo, hi) = (Vector2::new(14.0, 9.0), Vector2::new(16.0, 11.0));
        assert!(
            d.braking_path_enters(&at(15.0, 0.0), lo, hi),
            "at rest inside"
        );
        assert!(
            !d.braking_path_enters(&at(10.0, 0.0), lo, hi),
            "at rest outside"
        );
        assert!(
            d.braking_path_enters(&at(12.0, 4.0), lo, hi),
            "braking into it"
        );
        assert!(
            !d.braking_path_enters(&at(12.0, -4.0), lo, hi),
            "braking away"
        );
        let nan = Vector2::new(f32::NAN, 0.0);
        assert!(d.braking_path_enters(&at(10.0, 0.0), nan, hi));
        assert!(d.braking_path_enters(&at(12.0, -4.0), lo, nan));
    }

    #[test]
    fn the_stopping_disc_holds_every_flight_and_its_braking() {
        let d = paper();
        let mut rng = Rng::new(17);
        for _ in 0..2000 {
            let k = reachable(&d, &mut rng);
            let flights = 1 + rng.below(4);
            let (centre, radius) = d.stopping_disc(&k, flights);
            assert!(radius.is_finite() && radius >= 0.0);
            // Each segment between samples is straight, so its ends suffice.
            // The reach box the pin of a vehicle inside a disc relies on holds
            // it all too.
            let (lo, hi) = d.reach_box(&k, flights);
            let in_disc = |p: Vector2<f32>| (p - centre).norm() <= radius * (1.0 + 1e-5) + 1e-5;
            let in_box =
                |p: Vector2<f32>| (0..2).all(|a| p[a] >= lo[a] - 1e-4 && p[a] <= hi[a] + 1e-4);
            let inside = |p: Vector2<f32>| in_disc(p) && in_box(p);
            assert!(inside(k.position));
            let mut s = k;
            for _ in 0..flights {
                let u = Vector2::new(rng.uniform_in(-1.5, 1.5), rng.uniform_in(-1.5, 1.5));
                s = d.step(&s, u);
                assert!(inside(s.position), "{k:?} {u:?} {s:?}");
            }
            for _ in 0..MAX_STOPPING_STEPS + 1 {
                assert!(inside(s.position), "{k:?} {flights} {s:?}");
                s = d.step(&s, d.braking_control(&s));
            }
            assert!(inside(s.position), "{k:?} {flights} {s:?}");
            assert_eq!(s.velocity, Vector2::zeros(), "{k:?} at rest");
        }
    }

    #[test]
    fn braking_distance_matches_stepping() {
        let d = paper();
        for s in [0.0, 0.5, 1.0, 2.5, 3.0, 4.0] {
            let (mut v, mut dist): (f32, f32) = (s, 0.0);
            while v > 0.0 {
                v = (v - 1.0).max(0.0);
                dist += v;
            }
            assert!(
                (d.braking_distance(s) - dist).abs() < 1e-5,
                "{s}: {} vs {dist}",
                d.braking_distance(s)
            );
        }
    }

    #[test]
    fn box_respects_bounds_and_vehicles_never_leave_the_field() {
        let d = paper();
        let mut rng = Rng::new(11);
        for _ in 0..200 {
            let mut k = Kinematics {
                position: Vector2::new(rng.uniform_in(0.0, 40.0), rng.uniform_in(0.0, 40.0)),
                velocity: Vector2::zeros(),
            };
            for _ in 0..60 {
                let b = d.control_box(&k);
                assert!(b.lo[0] <= b.hi[0] && b.lo[1] <= b.hi[1]);
                assert!(b
                    .lo
                    .iter()
                    .chain(b.hi.iter())
                    .all(|u| u.abs() <= 1.0 + 1e-6));
                // Adversarial: push to a random corner of the box, or a wild control.
                let u = if rng.uniform() < 0.5 {
                    Vector2::new(
                        if rng.uniform() < 0.5 {
                            b.lo[0]
                        } else {
                            b.hi[0]
                        },
                        if rng.uniform() < 0.5 {
                            b.lo[1]
                        } else {
                            b.hi[1]
                        },
                    )
                } else {
                    Vector2::new(rng.normal() * 10.0, f32::NAN)
                };
                k = d.step(&k, u);
                assert!(d.check(&k).is_ok(), "{k:?}");
            }
        }
    }
}
