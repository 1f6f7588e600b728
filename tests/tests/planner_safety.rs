//! Safety and termination of Algorithm 1 (`planner::Planner`) over one time step, for
//! random teams of 2-4 vehicles clustered so that pairs start closer than d_min or
//! would collide if each flew to its own optimum, in both `Mode::Single` and
//! `Mode::Pairwise`, over a simulated perfect broadcast (every proposal reaches every
//! other vehicle on the next tick). Paper parameters: d_min = 2 m, gamma = 2,
//! beta_0 = 1, alpha = 0.5, round cap 10, settle 1e-3, eps = 0.05 m.
//!
//! Only cases where a safe plan verifiably exists are kept: a depth-first search
//! over a 5 x 5 grid of each vehicle's control box must find controls with every
//! predicted separation >= d_min.
//!
//! Asserted in every run (inside `run` and `Tally::report`, for every case):
//! - every vehicle ends with the same agreed (done) proposal and applies its entry,
//!   and every control lies in its vehicle's box;
//! - no proposal's round exceeds the round cap, no vehicle acts in more rounds than
//!   the cap (`Planner::rounds`), and with no losses the step ends within
//!   `round_cap * n + 1` ticks (one turn per tick);
//! - a plan agreed before the round cap (declared converged) is eps-feasible;
//! - with one vehicle silent (never begins, never answers) every other vehicle still
//!   finishes, agreeing, within `(round_cap + 1) * n * (timeout + 1)` ticks;
//! - pairwise mode on the real MI objective: every one of 30 plans is safe.
//!
//! The safety target, "every pair's predicted separation >= d_min - eps in >= 99.9 %
//! of the cases", is written as the `*_plans_are_safe` tests (2000 cases per mode
//! and goal kind, 10 000 for single mode with a common goal; real MI 100 + 30).
//! Measured with the default optimizer budget (160):
//!
//! | mode | objective | safe |
//! | --- | --- | --- |
//! | single | common goal | 9999/10000 = 99.99 % |
//! | single | individual goals | 2000/2000 |
//! | single | real MI | 100/100 |
//! | pairwise | common goal | 2000/2000 |
//! | pairwise | individual goals | 2000/2000 |
//! | pairwise | real MI | 30/30 |
//!
//! The round cap is what makes this hard. In single mode an unsafe plan at the cap
//! is typically a jam: each vehicle involved is already at its best response to the
//! plan, and more rounds do not help. In pairwise mode the violation shrinks only
//! by ~0.75 per round with an ample budget (vs 0.5 in single mode): the consensus
//! penalty against the other vehicles' copies pulls against the collision penalty
//! at equal weight. The default 160 evaluations spread over 2 n blocks (20 per
//! block for n = 4) stall it earlier; see `trace_convergence_of_a_crowded_team`.
//!
//! So when the cap comes with the plan still violating by more than eps, the
//! deciding vehicle repairs it (core `planner`): it descends on the collision
//! penalty alone, then if needed searches a grid of each box for a feasible plan
//! nearest the agreed one, and last falls back on everyone braking.
//!
//! Measured figures are printed with `eprintln!` (run with `--nocapture`).

mod planning_common;

use cosearch_core::optimize::{maximize_2d, OptimizerConfig};
use cosearch_core::planner::{Mode, Planner, PlannerConfig, Proposal, TeamObjective};
use cosearch_core::vehicle::{segment_separation, ControlBox, Dynamics, Kinematics};
use cosearch_core::{BearingSensor, Mi, MiMethod, MiScratch, Quadrature, Rng, Sensor};
use nalgebra::Vector2;
use planning_common::{self as common, Cloud, D_MIN, EPS, ROUND_CAP, TIMEOUT_TICKS};

/// Team capacity of the planners.
const V: usize = 4;
/// Required share of safe plans.
const MIN_SAFE_RATE: f64 = 0.999;

// ---------------------------------------------------------------------------
// Objectives

/// A cheap stand-in for MI: each vehicle is drawn to a goal point, either by a
/// quadratic bowl (unbounded, strong pull) or by a Gaussian bump (bounded and
/// saturating like MI). The pair term adds both and, for the bump, subtracts a
/// redundancy term so that two vehicles at the same place gain less than twice.
#[derive(Debug, Clone, Copy)]
struct Attraction {
    goal: Vector2<f32>,
    /// `None`: quadratic bowl; `Some(width)`: bump of that width, metres.
    bump: Option<f32>,
}

impl TeamObjective for Attraction {
    fn single(&mut self, at: Vector2<f32>) -> f32 {
        let d2 = (at - self.goal).norm_squared();
        match self.bump {
            None => -d2,
            Some(s) => (-0.5 * d2 / (s * s)).exp(),
        }
    }

    fn pair(&mut self, a: Vector2<f32>, b: Vector2<f32>) -> f32 {
        let (sa, sb) = (self.single(a), self.single(b));
        match self.bump {
            None => sa + sb,
            Some(_) => sa + sb - 0.5 * sa * sb,
        }
    }
}

/// The real thing: MI of the shared particle cloud (fast path, Q = 64).
struct MiObjective<'a> {
    mi: &'a Mi<'a, BearingSensor, MI_Q>,
    cloud: &'a Cloud,
    scratch: Box<
        MiScratch<{ common::CLOUD_CAP }, { cosearch_tests::full_work(common::CLOUD_CAP, MI_Q) }>,
    >,
}

const MI_Q: usize = 64;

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

// ---------------------------------------------------------------------------
// Scenarios

/// A random team clustered around a random point (walls included): positions within
/// 1.5-4 m of the centre, pairwise >= 1 m apart; at rest or moving (up to 2 m/s per
/// axis).
fn random_team(rng: &mut Rng, n: usize) -> Vec<Kinematics> {
    let centre = Vector2::new(
        rng.uniform_in(0.0, common::FIELD),
        rng.uniform_in(0.0, common::FIELD),
    );
    let radius = rng.uniform_in(1.5, 4.0);
    let moving = rng.uniform() < 0.5;
    loop {
        let team: Vec<Kinematics> = (0..n)
            .map(|_| {
                let p = centre
                    + Vector2::new(
                        rng.uniform_in(-radius, radius),
                        rng.uniform_in(-radius, radius),
                    );
                let v = if moving {
                    Vector2::new(rng.uniform_in(-2.0, 2.0), rng.uniform_in(-2.0, 2.0))
                } else {
                    Vector2::zeros()
                };
                Kinematics {
                    position: p.map(|c| c.clamp(0.0, common::FIELD)),
                    velocity: v,
                }
            })
            .collect();
        let pos: Vec<Vector2<f32>> = team.iter().map(|k| k.position).collect();
        if common::min_separation(&pos) >= 1.0 {
            return team;
        }
    }
}

/// Whether controls on a 5 x 5 grid of each box give every predicted pair >= d_min
/// (depth-first, pruning on the pairs fixed so far).
fn feasible(dynamics: &Dynamics, team: &[Kinematics]) -> bool {
    separable(dynamics, team, D_MIN)
}

/// Whether controls on a 5 x 5 grid of each box give every predicted pair >= `d`.
fn separable(dynamics: &Dynamics, team: &[Kinematics], d: f32) -> bool {
    let candidates: Vec<Vec<Vector2<f32>>> = team
        .iter()
        .map(|k| {
            let b = dynamics.control_box(k);
            let mut pts = Vec::new();
            for i in 0..5 {
                for j in 0..5 {
                    let u = Vector2::new(
                        b.lo[0] + (b.hi[0] - b.lo[0]) * i as f32 / 4.0,
                        b.lo[1] + (b.hi[1] - b.lo[1]) * j as f32 / 4.0,
                    );
                    pts.push(dynamics.next_position(k, u));
                }
            }
            pts
        })
        .collect();
    fn dfs(c: &[Vec<Vector2<f32>>], chosen: &mut Vec<Vector2<f32>>, d: f32) -> bool {
        let i = chosen.len();
        if i == c.len() {
            return true;
        }
        for x in &c[i] {
            if chosen.iter().all(|y| (x - y).norm() >= d) {
                chosen.push(*x);
                if dfs(c, chosen, d) {
                    return true;
                }
                chosen.pop();
            }
        }
        false
    }
    dfs(&candidates, &mut Vec::new(), d)
}

/// Whether the vehicles' individually best controls (penalty ignored) would
/// violate the separation: the planner has a real conflict to resolve.
fn conflicting<O: TeamObjective>(dynamics: &Dynamics, team: &[Kinematics], objs: &mut [O]) -> bool {
    let x: Vec<Vector2<f32>> = team
        .iter()
        .zip(objs.iter_mut())
        .map(|(k, o)| {
            let b = dynamics.control_box(k);
            let opt = maximize_2d(
                |u| o.single(dynamics.next_position(k, u)),
                &b,
                Some(b.clamp(Vector2::zeros())),
                &OptimizerConfig::default(),
            );
            dynamics.next_position(k, opt.x)
        })
        .collect();
    common::min_separation(&x) < D_MIN - EPS
}

// ---------------------------------------------------------------------------
// The broadcast medium

/// What one planning step produced.
#[derive(Debug, Clone)]
struct Outcome {
    /// The agreed controls (entries `0..n`).
    controls: Vec<Vector2<f32>>,
    /// Ticks until every live vehicle was done.
    ticks: u64,
    /// Round of the agreed proposal.
    round: u8,
}

/// Runs one step of Algorithm 1 over a perfect broadcast medium: tick 0 every live
/// vehicle begins; on every later tick each proposal sent on the previous tick
/// reaches every other live vehicle, then every live vehicle is polled. `silent`
/// never begins and never answers. Panics if the live vehicles do not all finish
/// with the same agreed plan within `max_ticks`, if a proposal's round exceeds the
/// cap, or if a vehicle acted in more rounds than the cap.
fn run<O: TeamObjective>(
    config: PlannerConfig,
    team: &[Kinematics],
    objs: &mut [O],
    silent: Option<usize>,
    max_ticks: u64,
) -> Outcome {
    let n = team.len();
    let dynamics = common::paper_dynamics();
    let live: Vec<usize> = (0..n).filter(|&i| Some(i) != silent).collect();
    let mut planners: Vec<Planner<V>> = (0..n)
        .map(|i| Planner::new(i, n, config, dynamics).unwrap())
        .collect();
    let mut air: Vec<Proposal<V>> = Vec::new();
    for &i in &live {
        air.extend(planners[i].begin(0, team, 0, &mut objs[i]).unwrap());
    }
    for tick in 1..=max_ticks {
        for p in std::mem::take(&mut air) {
            assert!(
                p.round <= config.round_cap,
                "round {} above the cap",
                p.round
            );
            for &i in live.iter().filter(|&&i| i != usize::from(p.from)) {
                air.extend(planners[i].on_proposal(&p, tick, &mut objs[i]));
            }
        }
        for &i in &live {
            air.extend(planners[i].poll(tick, &mut objs[i]));
        }
        if live.iter().all(|&i| planners[i].is_done()) {
            let agreed = *planners[live[0]].latest().unwrap();
            assert!(agreed.done);
            for &i in &live {
                let p = planners[i].latest().unwrap();
                assert!(p.done, "vehicle {i} holds the agreed proposal");
                assert_eq!(
                    p.controls[..n],
                    agreed.controls[..n],
                    "vehicle {i} agrees with vehicle {}",
                    live[0]
                );
                assert_eq!(planners[i].control(), Some(agreed.controls[i]));
            }
            for i in 0..n {
                let b: ControlBox = dynamics.control_box(&team[i]);
                assert!(
                    b.contains(&agreed.controls[i]),
                    "control {i} outside its box"
                );
            }
            let max_rounds_acted = live.iter().map(|&i| planners[i].rounds()).max().unwrap();
            assert!(
                agreed.round <= config.round_cap && max_rounds_acted <= config.round_cap,
                "agreed round {}, a vehicle acted in {max_rounds_acted} rounds",
                agreed.round
            );
            return Outcome {
                controls: agreed.controls[..n].to_vec(),
                ticks: tick,
                round: agreed.round,
            };
        }
    }
    panic!("planning did not finish within {max_ticks} ticks (silent: {silent:?})");
}

/// Tick bound without losses: one turn per tick, the round cap, one tick for the
/// agreed proposal to reach everyone.
fn lossless_ticks(n: usize) -> u64 {
    u64::from(ROUND_CAP) * n as u64 + 1
}

/// Tick bound with a silent vehicle: every turn of every round (and the final
/// decision) may wait out a timeout.
fn lossy_ticks(n: usize) -> u64 {
    (u64::from(ROUND_CAP) + 1) * n as u64 * (TIMEOUT_TICKS + 1)
}

// ---------------------------------------------------------------------------
// Tallies

#[derive(Debug, Default)]
struct Tally {
    cases: usize,
    infeasible_skipped: usize,
    close_start: usize,
    conflicts: usize,
    safe: usize,
    worst_violation: f32,
    /// Unsafe plans agreed before the round cap: the planner claimed convergence.
    unsafe_before_cap: usize,
    rounds: [usize; ROUND_CAP as usize + 1],
    max_ticks: u64,
}

impl Tally {
    fn add(&mut self, dynamics: &Dynamics, team: &[Kinematics], out: &Outcome, conflict: bool) {
        self.cases += 1;
        let start: Vec<Vector2<f32>> = team.iter().map(|k| k.position).collect();
        if common::min_separation(&start) < D_MIN {
            self.close_start += 1;
        }
        if conflict {
            self.conflicts += 1;
        }
        let x = common::next_positions(dynamics, team, &out.controls);
        let violation = D_MIN - common::min_separation(&x);
        if violation <= EPS {
            self.safe += 1;
        } else if out.round < ROUND_CAP {
            self.unsafe_before_cap += 1;
        }
        self.worst_violation = self.worst_violation.max(violation);
        self.rounds[usize::from(out.round)] += 1;
        self.max_ticks = self.max_ticks.max(out.ticks);
    }

    fn rate(&self) -> f64 {
        self.safe as f64 / self.cases as f64
    }

    fn report(&self, name: &str) {
        eprintln!(
            "{name}: {} cases ({} infeasible skipped; {} start closer than d_min, {} with \
             conflicting individual optima): safe {}/{} = {:.2} %, worst violation {:.3} m; \
             agreed round histogram (0..=10) {:?}; max ticks {}",
            self.cases,
            self.infeasible_skipped,
            self.close_start,
            self.conflicts,
            self.safe,
            self.cases,
            100.0 * self.rate(),
            self.worst_violation,
            self.rounds,
            self.max_ticks
        );
        // Convergence before the cap is declared only for an eps-feasible plan.
        assert_eq!(
            self.unsafe_before_cap, 0,
            "{name}: unsafe plans agreed as converged before the round cap"
        );
    }

    /// The safety property, and that the cases had conflicts worth resolving.
    fn assert_safe(&self, name: &str) {
        assert!(
            self.conflicts * 4 >= self.cases,
            "{name}: only {} of {} cases had conflicts; the test proves little",
            self.conflicts,
            self.cases
        );
        assert!(
            self.rate() >= MIN_SAFE_RATE,
            "{name}: only {}/{} = {:.2} % of the plans keep d_min - eps (need {} %)",
            self.safe,
            self.cases,
            100.0 * self.rate(),
            100.0 * MIN_SAFE_RATE
        );
    }
}

/// Where the cheap objectives draw the vehicles.
#[derive(Debug, Clone, Copy, PartialEq)]
enum Goals {
    /// All to one point within 3 m of the team's centre: what identical filters give
    /// (every vehicle fuses every measurement, so all see one landscape).
    Common,
    /// Each to its own point within 3 m of the centre: paths cross.
    Individual,
}

fn attractions(rng: &mut Rng, team: &[Kinematics], goals: Goals) -> Vec<Attraction> {
    let centre = team.iter().map(|k| k.position).sum::<Vector2<f32>>() / team.len() as f32;
    let bump = if rng.uniform() < 0.5 {
        None
    } else {
        Some(rng.uniform_in(1.0, 5.0))
    };
    let mut goal = || centre + Vector2::new(rng.uniform_in(-3.0, 3.0), rng.uniform_in(-3.0, 3.0));
    let shared = goal();
    team.iter()
        .map(|_| Attraction {
            goal: match goals {
                Goals::Common => shared,
                Goals::Individual => goal(),
            },
            bump,
        })
        .collect()
}

/// `cases` feasible random teams of 2-4 with cheap objectives, one step each.
fn cheap_cases(config: PlannerConfig, goals: Goals, cases: usize, seed: u64) -> Tally {
    let dynamics = common::paper_dynamics();
    let mut tally = Tally::default();
    let mut rng = Rng::new(seed);
    while tally.cases < cases {
        let n = 2 + rng.below(3) as usize;
        let team = random_team(&mut rng, n);
        let mut objs = attractions(&mut rng, &team, goals);
        if !feasible(&dynamics, &team) {
            tally.infeasible_skipped += 1;
            continue;
        }
        let conflict = conflicting(&dynamics, &team, &mut objs);
        let out = run(config, &team, &mut objs, None, lossless_ticks(n));
        tally.add(&dynamics, &team, &out, conflict);
    }
    tally
}

/// Default optimizer budget, 160 evaluations per turn.
fn paper(mode: Mode) -> PlannerConfig {
    common::paper_planner(mode)
}

const CHEAP_CASES: usize = 2000;

/// Termination and agreement (every assertion inside `run`: done within the lossless
/// tick bound, no proposal beyond the round cap, no vehicle acting in more rounds
/// than the cap, one agreed plan applied by all, controls in their boxes) on `cases`
/// teams per goal kind; the safety rate is printed, not asserted (the
/// `*_plans_are_safe` tests below assert the target).
fn terminate_and_report(mode: Mode, budgets: &[(usize, usize)], seed: u64) {
    for &(budget, cases) in budgets {
        let mut config = paper(mode);
        config.optimizer.max_evals = budget;
        for (goals, s) in [(Goals::Common, seed), (Goals::Individual, seed + 1)] {
            let t = cheap_cases(config, goals, cases, s);
            t.report(&format!(
                "{mode:?}, {goals:?} goal(s), budget {budget} (safety not asserted here)"
            ));
        }
    }
}

// Measured: 500 + 500 cases, safe 100 % (common goal) and 99.8 % (individual);
// agreed rounds 2..=10 (about two thirds at the cap), at most 41 ticks (bound for
// n = 4: 41).
#[test]
fn single_mode_terminates_within_the_round_cap_and_agrees() {
    terminate_and_report(Mode::Single, &[(160, 500)], 21);
}

// Measured: safe 250/250 and 250/250 (common / individual goals) at the default
// budget 160, 100/100 and 100/100 at budget 800.
#[test]
fn pairwise_mode_terminates_within_the_round_cap_and_agrees() {
    terminate_and_report(Mode::Pairwise, &[(160, 250), (800, 100)], 31);
}

// The safety target, >= 99.9 % safe plans, on 2000 cases per mode and goal kind
// (`--nocapture` prints the measured figures).

#[test]
fn single_mode_common_goal_plans_are_safe() {
    // 10 000 cases: at 2000 the count of jams (~0.15 %) is too noisy to judge 99.9 %.
    let t = cheap_cases(paper(Mode::Single), Goals::Common, 5 * CHEAP_CASES, 1);
    t.report("single, common goal");
    t.assert_safe("single, common goal");
}

#[test]
fn single_mode_individual_goal_plans_are_safe() {
    let t = cheap_cases(paper(Mode::Single), Goals::Individual, CHEAP_CASES, 2);
    t.report("single, individual goals");
    t.assert_safe("single, individual goals");
}

#[test]
fn pairwise_mode_common_goal_plans_are_safe() {
    let t = cheap_cases(paper(Mode::Pairwise), Goals::Common, CHEAP_CASES, 3);
    t.report("pairwise, common goal");
    t.assert_safe("pairwise, common goal");
}

#[test]
fn pairwise_mode_individual_goal_plans_are_safe() {
    let t = cheap_cases(paper(Mode::Pairwise), Goals::Individual, CHEAP_CASES, 4);
    t.report("pairwise, individual goals");
    t.assert_safe("pairwise, individual goals");
}

/// Whole flights: `flights` teams of 2-4 start at rest, >= d_min apart, within a
/// 12 m square, and plan every step towards one common goal 10-25 m away, which
/// jumps to the opposite side of the start after `STEPS / 2` steps, so the team
/// arrives at speed, has to stop together, then turns back through itself. Returns
/// (steps flown, steps in which two vehicles came closer than d_min - eps at any
/// time, smallest separation seen).
fn flights(mode: Mode, flights: usize, seed: u64) -> (usize, usize, f32) {
    const STEPS: usize = 10;
    let dynamics = common::paper_dynamics();
    let config = paper(mode);
    let mut rng = Rng::new(seed);
    let (mut steps, mut unsafe_steps, mut closest) = (0, 0, f32::INFINITY);
    for _ in 0..flights {
        let n = 2 + rng.below(3) as usize;
        let corner = Vector2::new(rng.uniform_in(0.0, 28.0), rng.uniform_in(0.0, 28.0));
        let mut team: Vec<Kinematics> = loop {
            let t: Vec<Kinematics> = (0..n)
                .map(|_| Kinematics {
                    position: corner
                        + Vector2::new(rng.uniform_in(0.0, 12.0), rng.uniform_in(0.0, 12.0)),
                    velocity: Vector2::zeros(),
                })
                .collect();
            let x: Vec<Vector2<f32>> = t.iter().map(|k| k.position).collect();
            if common::min_separation(&x) >= D_MIN {
                break t;
            }
        };
        let start = corner + Vector2::new(6.0, 6.0);
        let angle = rng.uniform_in(0.0, std::f32::consts::TAU);
        let reach = Vector2::new(angle.cos(), angle.sin()) * rng.uniform_in(10.0, 25.0);
        let clamp = |p: Vector2<f32>| p.map(|c| c.clamp(0.0, common::FIELD));
        for step in 0..STEPS {
            let goal = clamp(if step < STEPS / 2 {
                start + reach
            } else {
                start - reach
            });
            let mut objs: Vec<Attraction> =
                (0..n).map(|_| Attraction { goal, bump: None }).collect();
            let out = run(config, &team, &mut objs, None, lossless_ticks(n));
            let before = team.clone();
            for (k, u) in team.iter_mut().zip(&out.controls) {
                *k = dynamics.step(k, *u);
            }
            // Closest approach during the step, not only at its end: within a step
            // each vehicle moves in a straight line.
            let mut d = f32::INFINITY;
            for i in 0..n {
                for j in i + 1..n {
                    let (a, b) = ((&before[i], &team[i]), (&before[j], &team[j]));
                    d = d.min(segment_separation(
                        a.0.position,
                        a.1.position,
                        b.0.position,
                        b.1.position,
                    ));
                }
            }
            steps += 1;
            closest = closest.min(d);
            if d < D_MIN - EPS {
                unsafe_steps += 1;
            }
        }
    }
    (steps, unsafe_steps, closest)
}

// With the one-step constraint of Eq. 25 alone, two vehicles closing at speed can
// reach a state from which no control pair keeps d_min. The planner keeps the
// stopping paths apart, so "everyone brakes" is always feasible and every step of
// every flight must be safe. Measured: 0 of 3000 (single) and 0 of 1000 (pairwise)
// steps unsafe, closest 1.951 m.
#[test]
fn whole_flights_never_come_closer_than_d_min() {
    for (mode, seed, count) in [(Mode::Single, 41u64, 300), (Mode::Pairwise, 42, 100)] {
        let (steps, unsafe_steps, closest) = flights(mode, count, seed);
        eprintln!(
            "{mode:?}: {count} flights, {steps} steps, {unsafe_steps} closer than d_min - eps; \
             closest {closest:.3} m"
        );
        assert_eq!(unsafe_steps, 0, "{mode:?}: closest {closest} m");
    }
}

/// One step of Algorithm 1 over a radio that loses each proposal to each receiver
/// with probability `loss`: runs until every vehicle holds a confirmed plan (or a
/// tick cap), then returns what each flies ([`Planner::flight_control`])
/// and how many brake for want of a flyable plan.
fn lossy_step<O: TeamObjective>(
    config: PlannerConfig,
    team: &[Kinematics],
    objs: &mut [O],
    loss: f32,
    rng: &mut Rng,
) -> (Vec<Vector2<f32>>, usize) {
    let n = team.len();
    let dynamics = common::paper_dynamics();
    let mut planners: Vec<Planner<V>> = (0..n)
        .map(|i| Planner::new(i, n, config, dynamics).unwrap())
        .collect();
    let mut air: Vec<Proposal<V>> = Vec::new();
    for i in 0..n {
        air.extend(planners[i].begin(0, team, 0, &mut objs[i]).unwrap());
    }
    for tick in 1..=lossy_ticks(n) {
        if planners.iter().all(|p| p.is_confirmed()) {
            break;
        }
        for p in std::mem::take(&mut air) {
            for i in (0..n).filter(|&i| i != usize::from(p.from)) {
                if rng.uniform() >= loss {
                    air.extend(planners[i].on_proposal(&p, tick, &mut objs[i]));
                }
            }
        }
        for i in 0..n {
            air.extend(planners[i].poll(tick, &mut objs[i]));
        }
    }
    let controls: Vec<Vector2<f32>> = planners
        .iter()
        .map(|p| p.flight_control().unwrap())
        .collect();
    let braking = (0..n)
        .filter(|&i| controls[i] == dynamics.braking_control(&team[i]))
        .filter(|&i| planners[i].control() != Some(controls[i]))
        .count();
    (controls, braking)
}

// Under losses vehicles may finish on different plans or on none: each flies the
// agreed plan if it holds a flyable one, else brakes, and every plan is checked
// against any of its vehicles braking instead, and flown only once every teammate
// has been heard holding it. Without that confirmation, two vehicles could fly
// different agreed plans. Measured at 50% loss (seed 43, 150 flights of 10 steps):
// 224 of 4510 vehicle-steps braked, closest 1.951 m.
#[test]
fn lossy_flights_keep_d_min_when_vehicles_brake_without_a_plan() {
    const STEPS: usize = 10;
    let dynamics = common::paper_dynamics();
    let mut rng = Rng::new(43);
    let (mut steps, mut braked, mut flown, mut closest) = (0, 0, 0, f32::INFINITY);
    for (mode, count) in [(Mode::Single, 100), (Mode::Pairwise, 50)] {
        let config = paper(mode);
        for _ in 0..count {
            let n = 2 + rng.below(3) as usize;
            let mut team = loop {
                let t: Vec<Kinematics> = (0..n)
                    .map(|_| Kinematics {
                        position: Vector2::new(
                            rng.uniform_in(10.0, 18.0),
                            rng.uniform_in(10.0, 18.0),
                        ),
                        velocity: Vector2::zeros(),
                    })
                    .collect();
                let x: Vec<Vector2<f32>> = t.iter().map(|k| k.position).collect();
                if common::min_separation(&x) >= D_MIN {
                    break t;
                }
            };
            for step in 0..STEPS {
                // Everyone drawn to one point that moves: the penalty alone keeps them apart.
                let goal = Vector2::new(
                    14.0 + (step as f32).cos() * 6.0,
                    14.0 + (step as f32).sin() * 6.0,
                );
                let mut objs: Vec<Attraction> =
                    (0..n).map(|_| Attraction { goal, bump: None }).collect();
                let (controls, brakes) = lossy_step(config, &team, &mut objs, 0.5, &mut rng);
                let before = team.clone();
                for (k, u) in team.iter_mut().zip(&controls) {
                    *k = dynamics.step(k, *u);
                }
                for i in 0..n {
                    for j in i + 1..n {
                        closest = closest.min(segment_separation(
                            before[i].position,
                            team[i].position,
                            before[j].position,
                            team[j].position,
                        ));
                    }
                }
                steps += 1;
                braked += brakes;
                flown += n;
            }
        }
    }
    eprintln!(
        "50% loss: {steps} steps, {braked} of {flown} vehicle-steps braked; closest {closest:.3} m"
    );
    assert!(closest >= D_MIN - EPS, "closest {closest} m");
}

/// The real objective: MI of a 300-particle Gaussian cloud within 10 m of the team
/// (fast path, Q = 64), shared by every vehicle.
fn mi_cases(mode: Mode, cases: usize, seed: u64) -> Tally {
    let sensor = common::paper_sensor();
    let quad = Box::new(Quadrature::<MI_Q>::new(sensor.noise(), MI_Q).unwrap());
    let mi = Mi::new(&sensor, &quad, MiMethod::Fast).unwrap();
    let dynamics = common::paper_dynamics();
    let config = paper(mode);
    let mut tally = Tally::default();
    let mut rng = Rng::new(seed);
    while tally.cases < cases {
        // Pairwise MI costs O(Q^2) per pair term: keep those teams small.
        let n = 2 + rng.below(if mode == Mode::Single { 3 } else { 2 }) as usize;
        let team = random_team(&mut rng, n);
        let centre = team[0].position
            + Vector2::new(rng.uniform_in(-10.0, 10.0), rng.uniform_in(-10.0, 10.0));
        let std = Vector2::new(rng.uniform_in(0.5, 4.0), rng.uniform_in(0.5, 4.0));
        let cloud = common::blob(&mut rng, 300, centre, std);
        if !feasible(&dynamics, &team) {
            tally.infeasible_skipped += 1;
            continue;
        }
        let mut objs: Vec<MiObjective<'_>> = (0..n)
            .map(|_| MiObjective {
                mi: &mi,
                cloud: &cloud,
                scratch: Box::new(MiScratch::new()),
            })
            .collect();
        let conflict = conflicting(&dynamics, &team, &mut objs);
        let out = run(config, &team, &mut objs, None, lossless_ticks(n));
        tally.add(&dynamics, &team, &out, conflict);
    }
    tally
}

// Measured: 100/100 safe.
#[test]
fn single_mode_real_mi_plans_terminate_and_report_their_safety() {
    let t = mi_cases(Mode::Single, 100, 3);
    t.report(&format!(
        "single, real MI (N = 300, Q = {MI_Q}; safety not asserted here)"
    ));
}

#[test]
fn single_mode_real_mi_plans_are_safe() {
    let t = mi_cases(Mode::Single, 100, 3);
    t.report("single, real MI");
    t.assert_safe("single, real MI");
}

// Measured: 30/30 safe.
#[test]
fn pairwise_mode_real_mi_plans_are_safe() {
    let t = mi_cases(Mode::Pairwise, 30, 4);
    t.report("pairwise, real MI");
    t.assert_safe("pairwise, real MI");
}

// Measured: every case finishes, max 97 ticks against a bound of 176 for n = 4; the
// plan is safe among the live vehicles in 300/300 (single) and 299/300 (pairwise).
#[test]
fn a_silent_vehicle_does_not_stop_the_others() {
    let dynamics = common::paper_dynamics();
    for (mode, seed) in [(Mode::Single, 5u64), (Mode::Pairwise, 6)] {
        let mut rng = Rng::new(seed);
        let (mut max_ticks, mut max_round, mut live_safe) = (0u64, 0u8, 0);
        let cases = 300;
        for _ in 0..cases {
            let n = 2 + rng.below(3) as usize;
            let team = random_team(&mut rng, n);
            let goals = if rng.uniform() < 0.5 {
                Goals::Common
            } else {
                Goals::Individual
            };
            let mut objs = attractions(&mut rng, &team, goals);
            let silent = rng.below(n as u32) as usize;
            let out = run(paper(mode), &team, &mut objs, Some(silent), lossy_ticks(n));
            max_ticks = max_ticks.max(out.ticks);
            max_round = max_round.max(out.round);
            let live: Vec<Vector2<f32>> = common::next_positions(&dynamics, &team, &out.controls)
                .into_iter()
                .enumerate()
                .filter(|&(i, _)| i != silent)
                .map(|(_, x)| x)
                .collect();
            if common::min_separation(&live) >= D_MIN - EPS {
                live_safe += 1;
            }
        }
        eprintln!(
            "{mode:?}, one silent vehicle: {cases} cases all finished, agreeing; max ticks \
             {max_ticks} (bound for n = 4: {}), max agreed round {max_round}; plan safe among \
             the live vehicles in {live_safe}/{cases} (not asserted)",
            lossy_ticks(4)
        );
    }
}

/// Diagnostic, not a check: the largest violation after each round of one jammed
/// 4-vehicle case, in both modes and budgets (run with `--ignored --nocapture`).
#[test]
#[ignore = "diagnostic trace; prints, asserts nothing"]
fn trace_convergence_of_a_crowded_team() {
    let k = |x: f32, y: f32, vx: f32, vy: f32| Kinematics {
        position: Vector2::new(x, y),
        velocity: Vector2::new(vx, vy),
    };
    let team = [
        k(9.545_675, 34.459_91, -0.143_914_22, 0.357_492_2),
        k(8.452_109, 33.273_926, 0.913_075_45, 1.035_853_4),
        k(10.691_755, 35.037_636, 1.700_525_8, -0.109_982_49),
        k(6.066_566_5, 34.078_86, -1.037_321_8, -1.691_677_8),
    ];
    let goal = Vector2::new(7.478_181_4, 32.576_86);
    let dynamics = common::paper_dynamics();
    for (mode, evals, cap) in [
        (Mode::Single, 160, 10),
        (Mode::Pairwise, 160, 10),
        (Mode::Pairwise, 800, 10),
        (Mode::Pairwise, 800, 40),
    ] {
        let mut config = paper(mode);
        config.optimizer.max_evals = evals;
        config.round_cap = cap;
        let mut objs = [Attraction { goal, bump: None }; 4];
        let mut planners: Vec<Planner<V>> = (0..4)
            .map(|i| Planner::new(i, 4, config, dynamics).unwrap())
            .collect();
        let mut air: Vec<Proposal<V>> = Vec::new();
        for i in 0..4 {
            air.extend(planners[i].begin(0, &team, 0, &mut objs[i]).unwrap());
        }
        let mut line = String::new();
        for tick in 1..1000 {
            for p in std::mem::take(&mut air) {
                if p.from == 3 || p.done {
                    let x = common::next_positions(&dynamics, &team, &p.controls[..4]);
                    line += &format!(" r{}:{:.3}", p.round, D_MIN - common::min_separation(&x));
                }
                for i in (0..4).filter(|&i| i != usize::from(p.from)) {
                    air.extend(planners[i].on_proposal(&p, tick, &mut objs[i]));
                }
            }
            for i in 0..4 {
                air.extend(planners[i].poll(tick, &mut objs[i]));
            }
            if planners.iter().all(|p| p.is_done()) {
                break;
            }
        }
        eprintln!("{mode:?}, budget {evals}, cap {cap}: violation after each round:{line}");
    }
}
