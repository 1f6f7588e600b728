//! Bounded, derivative-free, allocation-free maximization over control boxes.
//!
//! - [`maximize_2d`]: a vehicle's own control. The MI landscape is multimodal, so
//!   a coarse global pass (a `coarse x coarse` grid over the box, shrunk to at most
//!   half the evaluation budget, plus the seed) picks the best two starts, each refined by a compass (pattern) search whose
//!   step halves when no neighbour improves.
//! - [`maximize_blocks`]: a team control vector, one 2-D block per vehicle (the
//!   pairwise mode's slack copy). Block-coordinate ascent seeded from the current
//!   proposal: each sweep re-optimizes every block with the others fixed.
//!
//! Invariants: at most `max_evals` evaluations; the result is always inside the box
//! and finite; NaN values of f count as -inf, so a point where f is NaN is never
//! chosen over one where it is a number. Deterministic: the same f gives the same
//! evaluation sequence.

use crate::vehicle::ControlBox;
use nalgebra::Vector2;

/// Budget and resolution of the optimizer.
#[derive(Debug, Clone, Copy, PartialEq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub struct OptimizerConfig {
    /// Grid points per axis of the coarse pass (>= 2).
    pub coarse: usize,
    /// Refinement stops when the step falls below this fraction of the box width
    /// (or reaches 0: a negative fraction refines until then; NaN does not refine).
    pub min_step: f32,
    /// Hard cap on evaluations of f (per call).
    pub max_evals: usize,
    /// Block-coordinate sweeps for team vectors.
    pub sweeps: usize,
}

/// A thorough budget (7, 1e-3, 160, 2), which the tests hold the optimizer to; the
/// paper presets fly 4, 48, 2, measured as good at a quarter of the planning cost
/// (docs/cost.md, "Optimizer budget").
impl Default for OptimizerConfig {
    fn default() -> Self {
        Self {
            coarse: 7,
            min_step: 1e-3,
            max_evals: 160,
            sweeps: 2,
        }
    }
}

/// The best point found.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Optimum {
    /// Arg-max, inside the box.
    pub x: Vector2<f32>,
    /// f at `x` (-inf if f was NaN everywhere it was evaluated).
    pub value: f32,
    /// Evaluations used.
    pub evals: usize,
}

fn score(v: f32) -> f32 {
    if v.is_nan() {
        f32::NEG_INFINITY
    } else {
        v
    }
}

struct Counter<F> {
    f: F,
    evals: usize,
    cap: usize,
}

impl<F: FnMut(Vector2<f32>) -> f32> Counter<F> {
    fn eval(&mut self, x: Vector2<f32>) -> Option<f32> {
        if self.evals >= self.cap {
            return None;
        }
        self.evals += 1;
        Some(score((self.f)(x)))
    }
}

/// Maximizes `f` over `bx`, starting the search from `seed` too if given (clamped
/// into the box).
pub fn maximize_2d(
    f: impl FnMut(Vector2<f32>) -> f32,
    bx: &ControlBox,
    seed: Option<Vector2<f32>>,
    cfg: &OptimizerConfig,
) -> Optimum {
    let mut c = Counter {
        f,
        evals: 0,
        cap: cfg.max_evals.max(1),
    };
    let width = bx.hi - bx.lo;
    // The coarse grid takes at most half the budget, so a small budget still spans
    // the whole box and leaves evaluations for refinement.
    let n = isqrt(c.cap / 2, cfg.coarse).max(2);
    // Best two starting points of the coarse pass: (value, x).
    let mut best = [(f32::NEG_INFINITY, seed.map_or(bx.center(), |s| bx.clamp(s))); 2];
    let mut offer = |v: f32, x: Vector2<f32>| {
        if v > best[0].0 {
            best[1] = best[0];
            best[0] = (v, x);
        } else if v > best[1].0 {
            best[1] = (v, x);
        }
    };
    if let Some(s) = seed {
        let x = bx.clamp(s);
        if let Some(v) = c.eval(x) {
            offer(v, x);
        }
    }
    let axis_points = |a: usize| if width[a] > 0.0 { n } else { 1 };
    'grid: for i in 0..axis_points(0) {
        for j in 0..axis_points(1) {
            let t = |k: usize, m: usize| {
                if m > 1 {
                    k as f32 / (m - 1) as f32
                } else {
                    0.5
                }
            };
            let at = |a: usize, t: f32| {
                let x = bx.lo[a] + width[a] * t;
                if x.is_finite() {
                    x
                } else {
                    // The width overflows f32 (a box wider than f32::MAX).
                    bx.lo[a] * (1.0 - t) + bx.hi[a] * t
                }
            };
            let x = Vector2::new(at(0, t(i, axis_points(0))), at(1, t(j, axis_points(1))));
            match c.eval(x) {
                Some(v) => offer(v, x),
                None => break 'grid,
            }
        }
    }
    let step0 = width / (2 * (n - 1)) as f32;
    let min_step = width * cfg.min_step;
    let mut result = best[0];
    for (k, &(v0, x0)) in best.iter().enumerate() {
        if k > 0 && (v0 == f32::NEG_INFINITY || x0 == best[0].1) {
            break;
        }
        let refined = compass(&mut c, bx, (v0, x0), step0, min_step);
        if refined.0 > result.0 {
            result = refined;
        }
    }
    Optimum {
        x: bx.clamp(result.1),
        value: result.0,
        evals: c.evals,
    }
}

/// Integer square root (floor) of x, at most `cap`.
fn isqrt(x: usize, cap: usize) -> usize {
    let mut r = 0;
    while r < cap && (r + 1).saturating_mul(r + 1) <= x {
        r += 1;
    }
    r
}

/// Compass search from `start`: try +-step on each axis, move to the best
/// improvement, halve the step when none improves.
fn compass<F: FnMut(Vector2<f32>) -> f32>(
    c: &mut Counter<F>,
    bx: &ControlBox,
    start: (f32, Vector2<f32>),
    mut step: Vector2<f32>,
    min_step: Vector2<f32>,
) -> (f32, Vector2<f32>) {
    let (mut v, mut x) = start;
    // `step > 0` too: a negative `min_step` must not keep a zero step (which
    // evaluates nothing) looping forever.
    let open = |a: usize, step: &Vector2<f32>| step[a] > min_step[a] && step[a] > 0.0;
    while (open(0, &step) || open(1, &step)) && c.evals < c.cap {
        let mut moved = false;
        let mut cand = (v, x);
        for (a, s) in [(0usize, 1.0f32), (0, -1.0), (1, 1.0), (1, -1.0)] {
            // `a` is 0 or 1; the `min` lets the optimizer see the index in bounds.
            let a = a.min(1);
            if step[a] <= 0.0 {
                continue;
            }
            let mut y = x;
            y[a] += s * step[a];
            let y = bx.clamp(y);
            if y == x {
                continue;
            }
            match c.eval(y) {
                Some(vy) if vy > cand.0 => {
                    cand = (vy, y);
                    moved = true;
                }
                Some(_) => {}
                None => break,
            }
        }
        if moved {
            (v, x) = cand;
        } else {
            step *= 0.5;
        }
    }
    (v, x)
}

/// Maximizes `f` over a team vector `x` (one 2-D block per entry of `boxes`) by
/// block-coordinate ascent from the current `x`, which holds the result on return.
/// The evaluation cap is shared over all blocks and sweeps. Returns f at the result.
pub fn maximize_blocks(
    mut f: impl FnMut(&[Vector2<f32>]) -> f32,
    boxes: &[ControlBox],
    x: &mut [Vector2<f32>],
    cfg: &OptimizerConfig,
) -> Optimum {
    let n = boxes.len().min(x.len());
    for b in 0..n {
        x[b] = boxes[b].clamp(x[b]);
    }
    let mut evals = 1;
    let mut value = score(f(x));
    let blocks = n.saturating_mul(cfg.sweeps.max(1));
    let mut remaining = cfg.max_evals.saturating_sub(1);
    for k in 0..blocks {
        // `n > 0` here (else `blocks` is 0); `max` spares a division-by-zero path.
        let b = k % n.max(1);
        // Spread what is left evenly over the blocks still to do.
        if remaining == 0 {
            break;
        }
        let budget = remaining / (blocks - k);
        if budget == 0 {
            continue;
        }
        let (Some(&keep), Some(bx)) = (x.get(b), boxes.get(b)) else {
            break; // b < n, within both: never
        };
        let sub = OptimizerConfig {
            max_evals: budget,
            ..*cfg
        };
        let opt = maximize_2d(
            |y| {
                if let Some(xb) = x.get_mut(b) {
                    *xb = y;
                }
                f(x)
            },
            bx,
            Some(keep),
            &sub,
        );
        evals += opt.evals;
        remaining -= opt.evals;
        // The seed is evaluated first, so opt.value >= f(keep) unless f is impure.
        let better = opt.value >= value;
        if better {
            value = opt.value;
        }
        if let Some(xb) = x.get_mut(b) {
            *xb = if better { opt.x } else { keep };
        }
    }
    Optimum {
        x: x.first().copied().unwrap_or_else(Vector2::zeros),
        value,
        evals,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn unit_box() -> ControlBox {
        ControlBox {
            lo: Vector2::new(-1.0, -1.0),
            hi: Vector2::new(1.0, 1.0),
        }
    }

    #[test]
    fn finds_an_interior_peak_and_respects_the_cap() {
        let target = Vector2::new(0.37, -0.61);
        let cfg = OptimizerConfig::default();
        let opt = maximize_2d(|u| -(u - target).norm_squared(), &unit_box(), None, &cfg);
        assert!((opt.x - target).norm() < 5e-3, "{opt:?}");
        assert!(opt.evals <= cfg.max_evals);
    }

    #[test]
    fn nan_everywhere_still_gives_a_point_in_the_box() {
        let bx = unit_box();
        let opt = maximize_2d(
            |_| f32::NAN,
            &bx,
            Some(Vector2::new(5.0, f32::NAN)),
            &OptimizerConfig::default(),
        );
        assert!(bx.contains(&opt.x) && opt.x.iter().all(|v| v.is_finite()));
        assert_eq!(opt.value, f32::NEG_INFINITY);
        // NaN in part of the box never wins over a number.
        let opt = maximize_2d(
            |u| if u[0] > 0.0 { f32::NAN } else { u[0] },
            &bx,
            None,
            &OptimizerConfig::default(),
        );
        assert!(opt.x[0] <= 0.0 && opt.value.is_finite());
    }

    #[test]
    fn degenerate_box_and_block_ascent() {
        let flat = ControlBox {
            lo: Vector2::new(0.5, -1.0),
            hi: Vector2::new(0.5, 1.0),
        };
        let opt = maximize_2d(|u| -u[1] * u[1], &flat, None, &OptimizerConfig::default());
        assert_eq!(opt.x[0], 0.5);
        assert!(opt.x[1].abs() < 1e-2);

        let targets = [
            Vector2::new(0.2, 0.1),
            Vector2::new(-0.5, 0.7),
            Vector2::new(0.9, -0.9),
        ];
        let boxes = [unit_box(); 3];
        let mut x = [Vector2::zeros(); 3];
        let cfg = OptimizerConfig {
            max_evals: 600,
            ..OptimizerConfig::default()
        };
        let opt = maximize_blocks(
            |xs| {
                -xs.iter()
                    .zip(&targets)
                    .map(|(a, b)| (a - b).norm_squared())
                    .sum::<f32>()
            },
            &boxes,
            &mut x,
            &cfg,
        );
        assert!(opt.evals <= 600);
        for (a, b) in x.iter().zip(&targets) {
            assert!((a - b).norm() < 1e-2, "{x:?}");
        }
    }
}
