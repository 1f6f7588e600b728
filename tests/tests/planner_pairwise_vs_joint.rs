//! Pairwise Algorithm 1 against the centralized reference for two vehicles.
//!
//! For a team of two, the pairwise objective of either vehicle is
//! `V_p = -(n - 2) I(z_i) + I(z_i, z_j) = I(z_1, z_2; theta)`, the exact joint MI,
//! which is what `planner::centralized` maximizes when given `Mi::joint` with two
//! positions. So `Mode::Pairwise` run over a perfect broadcast and the centralized
//! solver pose the same problem (objective minus collision penalty over beta, same
//! schedule, same round cap); they differ in the solver: Algorithm 1 passes the team
//! copy around with a consensus penalty, the centralized one runs block-coordinate
//! ascent directly. Both are local optimizers on a multimodal landscape, so the
//! primary criterion is the objective value: the joint MI at the agreed controls
//! within 1 % of the centralized one (relative to the larger). The controls
//! themselves (|du| <= 0.05 per axis) are the secondary criterion, reported.
//!
//! Scenario: a random Gaussian cloud (300 particles, Q = 64, fast path) 5-15 m from a
//! team of two 1-8 m apart (half the cases closer than 3 m, so the collision penalty
//! couples them), kept only when the landscape is not degenerate (the joint MI over a
//! 5 x 5 grid of each box varies by > 0.05 nats).
//!
//! Two optimizer budgets: the default 160 evaluations per call (40 per block and
//! sweep here), and 600.
//!
//! Asserted, for each budget: the joint MI values agree within 1 % in >= 90 % of the
//! cases (two local searches on a multimodal landscape may legitimately end on
//! different peaks), and both plans keep d_min - eps.
//!
//! Measured (16 cases per budget, seed 11; `--nocapture` prints it): values within
//! 1 % in 15/16 at budget 160 (the other 5.8 % short) and 16/16 at 600 (worst
//! 0.5 %); controls within 0.05 per axis in 15/16 and 16/16. For n = 2 both solvers
//! are block-coordinate ascent from the same hover start; the consensus penalty only
//! adds a proximal pull.

mod planning_common;

use cosearch_core::planner::{centralized, Mode, Planner, PlannerConfig, Proposal, TeamObjective};
use cosearch_core::vehicle::Kinematics;
use cosearch_core::{BearingSensor, Mi, MiMethod, MiScratch, Quadrature, Rng, Sensor};
use nalgebra::Vector2;
use planning_common::{self as common, Cloud, D_MIN, EPS};

const Q: usize = 64;
const V: usize = 2;
const CASES: usize = 16;
/// Values within this fraction count as equal.
const VALUE_TOL: f32 = 0.01;
/// Controls within this, per axis, count as equal.
const CONTROL_TOL: f32 = 0.05;

type Scratch =
    MiScratch<{ common::CLOUD_CAP }, { cosearch_tests::full_work(common::CLOUD_CAP, Q) }>;

struct MiObjective<'a> {
    mi: &'a Mi<'a, BearingSensor, Q>,
    cloud: &'a Cloud,
    scratch: Box<Scratch>,
}

impl TeamObjective for MiObjective<'_> {
    fn single(&mut self, at: Vector2<f32>) -> f32 {
        self.mi
            .single(self.cloud, at, &mut self.scratch)
            .map_or(f32::NAN, |r| r.mi)
    }

    fn pair(&mut self, a: Vector2<f32>, b: Vector2<f32>) -> f32 {
        self.mi
            .pair(self.cloud, a, b, &mut self.scratch)
            .map_or(f32::NAN, |r| r.mi)
    }
}

/// Algorithm 1 in pairwise mode over a perfect broadcast; the agreed controls.
fn pairwise_plan(
    config: PlannerConfig,
    team: &[Kinematics],
    objs: &mut [MiObjective<'_>],
) -> [Vector2<f32>; V] {
    let dynamics = common::paper_dynamics();
    let mut planners: Vec<Planner<V>> = (0..V)
        .map(|i| Planner::new(i, V, config, dynamics).unwrap())
        .collect();
    let mut air: Vec<Proposal<V>> = Vec::new();
    for i in 0..V {
        air.extend(planners[i].begin(0, team, 0, &mut objs[i]).unwrap());
    }
    for tick in 1..=u64::from(config.round_cap) * V as u64 + 1 {
        for p in std::mem::take(&mut air) {
            for i in (0..V).filter(|&i| i != usize::from(p.from)) {
                air.extend(planners[i].on_proposal(&p, tick, &mut objs[i]));
            }
        }
        for i in 0..V {
            air.extend(planners[i].poll(tick, &mut objs[i]));
        }
        if planners.iter().all(|p| p.is_done()) {
            let agreed = planners[0].latest().unwrap().controls;
            assert_eq!(planners[1].latest().unwrap().controls, agreed);
            return agreed;
        }
    }
    panic!("pairwise planning did not finish");
}

#[derive(Debug, Clone, Copy)]
struct Comparison {
    pairwise: f32,
    joint: f32,
    du: f32,
    feasible: bool,
}

impl Comparison {
    fn values_agree(&self) -> bool {
        (self.pairwise - self.joint).abs() <= VALUE_TOL * self.pairwise.max(self.joint)
    }
    /// Relative gap `(pairwise - joint) / max`, negative when pairwise is worse.
    fn gap(&self) -> f32 {
        (self.pairwise - self.joint) / self.pairwise.max(self.joint)
    }
}

fn compare(max_evals: usize, seed: u64) -> Vec<Comparison> {
    let sensor = common::paper_sensor();
    let quad = Box::new(Quadrature::<Q>::new(sensor.noise(), Q).unwrap());
    let mi = Mi::new(&sensor, &quad, MiMethod::Fast).unwrap();
    let dynamics = common::paper_dynamics();
    let mut config = common::paper_planner(Mode::Pairwise);
    config.optimizer.max_evals = max_evals;
    let mut scratch = Box::new(Scratch::new());
    let mut rng = Rng::new(seed);
    let mut out = Vec::new();
    while out.len() < CASES {
        // Two vehicles 1-8 m apart (half the cases closer than 3 m, so the collision
        // penalty couples them), at rest or moving, away from the walls.
        let a = Vector2::new(rng.uniform_in(5.0, 35.0), rng.uniform_in(5.0, 35.0));
        let angle = rng.uniform_in(-std::f32::consts::PI, std::f32::consts::PI);
        let dist = if rng.uniform() < 0.5 {
            rng.uniform_in(1.0, 3.0)
        } else {
            rng.uniform_in(3.0, 8.0)
        };
        let b = a + dist * Vector2::new(angle.cos(), angle.sin());
        let v = |rng: &mut Rng| {
            if rng.uniform() < 0.5 {
                Vector2::zeros()
            } else {
                Vector2::new(rng.uniform_in(-2.0, 2.0), rng.uniform_in(-2.0, 2.0))
            }
        };
        let team = [
            Kinematics {
                position: a,
                velocity: v(&mut rng),
            },
            Kinematics {
                position: b.map(|c| c.clamp(0.0, common::FIELD)),
                velocity: v(&mut rng),
            },
        ];
        let dir = rng.uniform_in(-std::f32::consts::PI, std::f32::consts::PI);
        let centre = 0.5 * (a + b) + rng.uniform_in(5.0, 15.0) * Vector2::new(dir.cos(), dir.sin());
        let std = Vector2::new(rng.uniform_in(0.5, 4.0), rng.uniform_in(0.5, 4.0));
        let cloud = common::blob(&mut rng, 300, centre, std);
        let mut joint =
            |x: &[Vector2<f32>]| mi.joint(&cloud, x, &mut scratch).map_or(f32::NAN, |r| r.mi);
        // Non-degenerate landscape: the joint MI varies over the boxes.
        let boxes = team.map(|k| dynamics.control_box(&k));
        let (mut lo, mut hi) = (f32::INFINITY, f32::NEG_INFINITY);
        for i in 0..25 {
            for j in 0..25 {
                let u = |bx: &cosearch_core::vehicle::ControlBox, k: usize| {
                    Vector2::new(
                        bx.lo[0] + (bx.hi[0] - bx.lo[0]) * (k / 5) as f32 / 4.0,
                        bx.lo[1] + (bx.hi[1] - bx.lo[1]) * (k % 5) as f32 / 4.0,
                    )
                };
                let x = [
                    dynamics.next_position(&team[0], u(&boxes[0], i)),
                    dynamics.next_position(&team[1], u(&boxes[1], j)),
                ];
                let v = joint(&x);
                lo = lo.min(v);
                hi = hi.max(v);
            }
        }
        if !(hi - lo > 0.05) {
            continue;
        }
        let reference = centralized::<V>(&team, &dynamics, &config, &mut joint).unwrap();
        let mut objs: Vec<MiObjective<'_>> = (0..V)
            .map(|_| MiObjective {
                mi: &mi,
                cloud: &cloud,
                scratch: Box::new(Scratch::new()),
            })
            .collect();
        let plan = pairwise_plan(config, &team, &mut objs);
        let xp = common::next_positions(&dynamics, &team, &plan);
        let xc = common::next_positions(&dynamics, &team, &reference);
        let du = (0..V)
            .map(|i| (plan[i] - reference[i]).abs().max())
            .fold(0.0f32, f32::max);
        out.push(Comparison {
            pairwise: joint(&xp),
            joint: joint(&xc),
            du,
            feasible: common::min_separation(&xp) >= D_MIN - EPS
                && common::min_separation(&xc) >= D_MIN - EPS,
        });
    }
    out
}

fn summarize(name: &str, cs: &[Comparison]) -> usize {
    let agree = cs.iter().filter(|c| c.values_agree()).count();
    let close = cs.iter().filter(|c| c.du <= CONTROL_TOL).count();
    let better = cs.iter().filter(|c| c.gap() > VALUE_TOL).count();
    let worse = cs.iter().filter(|c| c.gap() < -VALUE_TOL).count();
    let worst = cs.iter().map(|c| c.gap()).fold(0.0f32, f32::min);
    let gaps: Vec<String> = cs
        .iter()
        .map(|c| format!("{:.3}/{:.3}", c.pairwise, c.joint))
        .collect();
    eprintln!(
        "{name}: {} cases; joint MI within 1 %: {agree}; pairwise better by > 1 %: {better}, \
         worse: {worse} (worst {:.1} %); controls within {CONTROL_TOL}: {close}; \
         joint MI pairwise/centralized [{}]",
        cs.len(),
        100.0 * worst,
        gaps.join(" ")
    );
    for c in cs {
        assert!(c.feasible, "{name}: both plans keep d_min - eps: {c:?}");
        assert!(c.pairwise.is_finite() && c.joint.is_finite(), "{c:?}");
    }
    agree
}

#[test]
fn pairwise_matches_the_centralized_joint_optimum_with_enough_budget() {
    let cs = compare(600, 11);
    let agree = summarize("budget 600", &cs);
    assert!(
        agree * 10 >= cs.len() * 9,
        "values within 1 % in only {agree}/{} cases",
        cs.len()
    );
}

#[test]
fn pairwise_matches_the_centralized_joint_optimum_with_the_default_budget() {
    let cs = compare(160, 11);
    let agree = summarize("budget 160", &cs);
    assert!(
        agree * 10 >= cs.len() * 9,
        "values within 1 % in only {agree}/{} cases",
        cs.len()
    );
}
