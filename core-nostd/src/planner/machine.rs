//! The protocol machine of Algorithm 1: one vehicle's turns, timeouts, agreement
//! and confirmation (see the module docs of [`crate::planner`]).
//!
//! Invariants: controls in every proposal lie in their vehicle's feasible box;
//! every call is total (bad input gets a [`PlanError`], unknown or stale
//! proposals are ignored); once a plan is agreed the vehicle never switches to
//! another in the same step.

use super::{
    braked_states, head, Mode, PlanError, PlannerConfig, Proposal, Staleness, TeamObjective,
};
use crate::mask::{bit, team as team_mask};
use crate::vehicle::{ControlBox, Dynamics, Kinematics};
use nalgebra::Vector2;

#[derive(Debug, Clone, Copy, PartialEq)]
enum Phase {
    Idle,
    Waiting {
        since: u64,
    },
    /// Agreed; the plan is broadcast again every timeout from `since`.
    Done {
        since: u64,
    },
}

/// One vehicle's side of Algorithm 1, for teams of up to V vehicles.
#[derive(Debug, Clone)]
pub struct Planner<const V: usize> {
    id: usize,
    n: usize,
    pub(super) config: PlannerConfig,
    pub(super) dynamics: Dynamics,
    step: u32,
    pub(super) team: [Kinematics; V],
    /// Each vehicle's next state if it brakes instead of flying the plan.
    pub(super) braked: [Kinematics; V],
    pub(super) boxes: [ControlBox; V],
    /// Per vehicle: the radius of the disc a presumed-failed teammate stands for
    /// (`presume_failed`), else `None`.
    pub(super) margins: [Option<f32>; V],
    /// Per vehicle: the steps it may have flown plans since last heard
    /// (`set_flights`; 1 unless told).
    pub(super) flights: [u32; V],
    latest: Option<Proposal<V>>,
    pub(super) copies: [Option<[Vector2<f32>; V]>; V],
    phase: Phase,
    rounds_acted: u8,
    pub(super) staleness: Staleness,
    /// Vehicles heard holding the agreed plan (the own bit once done).
    confirmed: u32,
    /// Vehicles whose boxes are pinned to braking this step
    /// (`pin_inside_discs`).
    pub(super) pinned: u32,
}

impl<const V: usize> Planner<V> {
    const CAPACITY_OK: () = assert!(V >= 1 && V <= 32);

    /// Planner of vehicle `id` in a team of `n`.
    pub fn new(
        id: usize,
        n: usize,
        config: PlannerConfig,
        dynamics: Dynamics,
    ) -> Result<Self, PlanError> {
        let () = Self::CAPACITY_OK;
        if n == 0 || n > V || id >= n {
            return Err(PlanError::Team);
        }
        config.validate()?;
        Ok(Self {
            id,
            n,
            config,
            dynamics,
            ..Self::unset()
        })
    }

    /// A planner of no team, held only by an agent not yet built
    /// (`Agent::empty`), which never calls it.
    pub(crate) fn unset() -> Self {
        let zero_box = ControlBox {
            lo: Vector2::zeros(),
            hi: Vector2::zeros(),
        };
        Self {
            id: 0,
            n: 0,
            config: PlannerConfig::unset(),
            dynamics: Dynamics::unset(),
            step: 0,
            team: [Kinematics::default(); V],
            braked: [Kinematics::default(); V],
            boxes: [zero_box; V],
            margins: [None; V],
            flights: [1; V],
            latest: None,
            copies: [None; V],
            phase: Phase::Idle,
            rounds_acted: 0,
            staleness: Staleness::default(),
            confirmed: 0,
            pinned: 0,
        }
    }

    /// Team size as an index bound: `n`, which [`Self::new`] keeps in `1..=V`
    /// (the clamp only lets the optimizer see it, for the panic-never check).
    pub(super) fn n(&self) -> usize {
        self.n.clamp(1, V)
    }

    /// Own id as an index bound: `id`, which [`Self::new`] keeps below `n <= V`.
    pub(super) fn id(&self) -> usize {
        self.id.min(V - 1)
    }

    /// The configuration.
    pub fn config(&self) -> &PlannerConfig {
        &self.config
    }

    /// Starts planning time step `step` for the team in state `team` (all n
    /// vehicles, by id), every state of this step. Vehicle 0 acts at once and
    /// returns its proposal; the others wait. The state is unchanged on `Err`.
    pub fn begin(
        &mut self,
        step: u32,
        team: &[Kinematics],
        tick: u64,
        objective: &mut impl TeamObjective,
    ) -> Result<Option<Proposal<V>>, PlanError> {
        self.begin_from(step, team, Staleness::default(), tick, objective)
    }

    /// [`Self::begin`] from states of which `staleness` are older than this step:
    /// the team keeps planning until proposals carrying those states arrive (or the
    /// round cap), and a plan made without them is not flyable
    /// ([`Proposal::flyable_by`]). The own bit is ignored.
    pub fn begin_from(
        &mut self,
        step: u32,
        team: &[Kinematics],
        staleness: Staleness,
        tick: u64,
        objective: &mut impl TeamObjective,
    ) -> Result<Option<Proposal<V>>, PlanError> {
        if team.len() != self.n() {
            return Err(PlanError::Team);
        }
        for k in team {
            self.dynamics.check(k).map_err(PlanError::State)?;
        }
        // Only teammates' bits: the own one, and any beyond the team, never clear.
        let mates = team_mask(self.n()) & !bit(self.id());
        let lost = staleness.lost & mates;
        self.staleness = Staleness {
            stale: staleness.stale & mates & !lost,
            lost,
        };
        self.step = step;
        let n = self.n();
        self.team[..n].copy_from_slice(team);
        self.braked = braked_states(&self.dynamics, team);
        for (b, k) in self.boxes.iter_mut().zip(team) {
            *b = self.dynamics.control_box(k);
        }
        self.margins = [None; V];
        for (i, k) in team.iter().enumerate() {
            if lost & bit(i) != 0 {
                self.presume_failed(i, k);
            }
        }
        self.pin_inside_discs(team);
        // Everyone builds the same initial solution (round 0: hover, clamped into the
        // boxes), as if vehicle n-1 had sent it.
        let mut controls = [Vector2::zeros(); V];
        for (c, b) in controls.iter_mut().zip(head(&self.boxes, n)) {
            *c = b.clamp(Vector2::zeros());
        }
        let initial = Proposal {
            from: (n - 1) as u8,
            step,
            round: 0,
            beta: self.config.schedule.beta0(),
            done: false,
            n: self.n() as u8,
            controls,
            reference: controls,
            // `team` holds n >= 1 states (checked above).
            state: team.last().copied().unwrap_or_default(),
            stale: 0,
            lost: 0,
        };
        self.latest = Some(initial);
        self.copies = [None; V];
        self.rounds_acted = 0;
        self.confirmed = 0;
        self.phase = Phase::Waiting { since: tick };
        Ok(if self.id() == 0 {
            Some(self.act(initial, tick, objective))
        } else {
            None
        })
    }

    /// Takes no part in planning step `step`: idle until the next
    /// [`Self::begin_from`], so it makes, holds and confirms no plan, and
    /// [`Self::flight_control`] is `None` (the caller brakes). Without this
    /// vehicle's confirmation no teammate that hears it flies a plan this step.
    pub fn stand_down(&mut self, step: u32) {
        self.step = step;
        self.phase = Phase::Idle;
        self.latest = None;
        self.copies = [None; V];
        self.confirmed = 0;
        self.rounds_acted = 0;
    }

    /// Takes a proposal heard on the radio; returns this vehicle's proposal when it
    /// is its turn. Proposals for another step, from outside the team, malformed
    /// (non-finite, controls beyond u_max, an invalid sender state) or older than
    /// the newest known are ignored, except that a well-formed one still delivers
    /// its sender's state ([`Self::observe`]).
    pub fn on_proposal(
        &mut self,
        p: &Proposal<V>,
        tick: u64,
        objective: &mut impl TeamObjective,
    ) -> Option<Proposal<V>> {
        if self.phase == Phase::Idle || !self.well_formed(p) {
            return None;
        }
        let from = usize::from(p.from);
        self.observe(from, p.step, &p.state);
        if self.is_done() {
            // Never switch plans once done (others may count us as holding ours);
            // a teammate heard holding the same plan confirms it.
            if self
                .latest
                .is_some_and(|l| p.done && l.same_plan(p, self.n()))
            {
                self.confirmed |= bit(from);
            }
            return None;
        }
        if self.latest.is_some_and(|l| p.key() <= l.key()) {
            return None;
        }
        self.latest = Some(*p);
        // `well_formed` checked from < n <= V.
        if let Some(copy) = self.copies.get_mut(from) {
            *copy = Some(p.controls);
        }
        if p.done {
            self.phase = Phase::Done { since: tick };
            self.confirmed = bit(self.id()) | bit(from);
            // Holding a plan confirms it to the others: only one this vehicle
            // may fly. A refuser stays silent and brakes, so the plan's maker
            // never counts it in (it brakes too, rather than fly around a
            // teammate it presumed failed that others still hear).
            return self.may_fly(p).then(|| self.rebroadcast(p));
        }
        self.phase = Phase::Waiting { since: tick };
        if usize::from(p.from) == (self.id() + self.n() - 1) % self.n() {
            Some(self.act(*p, tick, objective))
        } else {
            None
        }
    }

    /// The agreed plan `p` as this vehicle broadcasts it: "I hold it too".
    fn rebroadcast(&self, p: &Proposal<V>) -> Proposal<V> {
        Proposal {
            from: self.id() as u8,
            state: self.team[self.id()],
            ..*p
        }
    }

    /// Whether every teammate the agreed plan does not presume failed has been
    /// heard holding it: only then can no teammate fly another plan, so only then
    /// is it flown ([`Self::flight_control`]). False before the plan is agreed.
    pub fn is_confirmed(&self) -> bool {
        let all = team_mask(self.n());
        match self.latest {
            Some(p) if self.is_done() => (self.confirmed | p.lost) & all == all,
            _ => false,
        }
    }

    /// Whether the agreed plan may be flown here: flyable by this vehicle
    /// ([`Proposal::flyable_by`]), and presuming failed no teammate this vehicle
    /// still hears from (one vehicle's view alone must not drop a live teammate).
    fn may_fly(&self, p: &Proposal<V>) -> bool {
        p.flyable_by(self.id())
            && p.lost & !self.staleness.lost == 0
            && super::has_quorum(self.n(), p.lost)
    }

    /// Whether nothing is left to wait for this step: the agreed plan is
    /// confirmed ([`Self::is_confirmed`]), or it is one this vehicle may not fly
    /// anyway (it brakes, [`Self::flight_control`]).
    pub fn is_settled(&self) -> bool {
        match self.latest {
            Some(p) if self.is_done() => self.is_confirmed() || !self.may_fly(&p),
            _ => false,
        }
    }

    /// Takes teammate `id`'s state at `step` (from its measurement or proposal):
    /// if that is the step being planned, the plan uses it from now on. Ignored for
    /// the own id, ids outside the team, invalid states, and before [`Self::begin`].
    pub fn observe(&mut self, id: usize, step: u32, state: &Kinematics) {
        if self.phase == Phase::Idle || step != self.step || id >= self.n() || id == self.id() {
            return;
        }
        if self.dynamics.check(state).is_err() {
            return;
        }
        self.team[id] = *state;
        self.braked[id] = self
            .dynamics
            .step(state, self.dynamics.braking_control(state));
        // A pin stays (from the new state): braking is never unsafe, and the
        // discs it was pinned by are not all known here any more.
        self.boxes[id] = self.dynamics.control_box(state);
        if self.pinned & bit(id) != 0 {
            self.pin(id);
        }
        self.margins[id] = None;
        self.staleness.stale &= !bit(id);
        self.staleness.lost &= !bit(id);
    }

    /// The teammates whose states this step the plan still lacks.
    pub fn staleness(&self) -> Staleness {
        self.staleness
    }

    /// Advances time: after `timeout_ticks` without hearing a proposal, acts on the
    /// newest known one (skipping the silent predecessor). Once done, returns the
    /// agreed plan again every `timeout_ticks`, so that teammates that missed it can
    /// still adopt it, and confirm it ([`Self::is_confirmed`]), before the deadline.
    pub fn poll(&mut self, tick: u64, objective: &mut impl TeamObjective) -> Option<Proposal<V>> {
        match (self.phase, self.latest) {
            (Phase::Waiting { since }, Some(latest))
                if tick.saturating_sub(since) >= self.timeout_for(&latest) =>
            {
                Some(self.act(latest, tick, objective))
            }
            (Phase::Done { since }, Some(latest))
                if tick.saturating_sub(since) >= self.config.timeout_ticks =>
            {
                self.phase = Phase::Done { since: tick };
                self.may_fly(&latest).then(|| self.rebroadcast(&latest))
            }
            _ => None,
        }
    }

    /// Ticks to wait after `latest` before acting on it: `timeout` times this
    /// vehicle's distance after the sender in the order, so the first live
    /// successor of a silent vehicle acts first, the next one only if that one is
    /// silent too, and the sender itself last.
    fn timeout_for(&self, latest: &Proposal<V>) -> u64 {
        let from = usize::from(latest.from);
        let d = (self.id() + self.n() - from - 1) % self.n() + 1;
        self.config.timeout_ticks.saturating_mul(d as u64)
    }

    /// Whether this vehicle brakes this step whatever the plan says: its
    /// braking path passes through a presumed-failed teammate's reach box
    /// (`pin_inside_discs`).
    pub fn is_pinned(&self) -> bool {
        self.phase != Phase::Idle && self.pinned & bit(self.id()) != 0
    }

    /// Whether the step's plan is agreed (or given up on by the round cap).
    pub fn is_done(&self) -> bool {
        matches!(self.phase, Phase::Done { .. })
    }

    /// This vehicle's control from the newest known proposal: the agreed one once
    /// done, else the best known so far (not necessarily safe to fly: see
    /// [`Self::flight_control`]).
    pub fn control(&self) -> Option<Vector2<f32>> {
        self.latest
            .map(|p| self.boxes[self.id()].clamp(p.controls[self.id()]))
    }

    /// The control to fly this step: the own entry of a confirmed agreed plan
    /// ([`Self::is_confirmed`]) that is flyable ([`Proposal::flyable_by`]) and
    /// presumes failed no teammate this vehicle still hears from, else the braking
    /// control. Every plan is
    /// checked against any of its vehicles braking instead, so a team in which
    /// each vehicle flies the agreed plan or brakes keeps its separation, whatever
    /// the radio lost. `None` before [`Self::begin`].
    pub fn flight_control(&self) -> Option<Vector2<f32>> {
        if self.phase == Phase::Idle {
            return None;
        }
        let bx = &self.boxes[self.id()];
        Some(match self.latest {
            Some(p) if self.is_confirmed() && self.may_fly(&p) => bx.clamp(p.controls[self.id()]),
            _ => bx.clamp(self.dynamics.braking_control(&self.team[self.id()])),
        })
    }

    /// Tells the planner that teammate `id`, if presumed failed at the next
    /// [`Self::begin_from`], may have flown plans for `steps` steps since it was
    /// last heard: the agent counts the steps with a plan in flight that flies it
    /// ([`Self::plan_in_flight`]), and the one it was heard at. Ignored outside
    /// the team.
    pub fn set_flights(&mut self, id: usize, steps: u32) {
        if let Some(f) = self.flights.get_mut(id) {
            *f = steps.max(1);
        }
    }

    /// The agreed plan teammates may fly this step as far as this vehicle
    /// knows: one it holds (may fly, so it confirms it), or one presuming it
    /// failed, which a quorum may fly without it. A plan it refused for dropping
    /// a teammate it hears is neither: without its confirmation nobody flies it.
    pub fn plan_in_flight(&self) -> Option<&Proposal<V>> {
        let me = bit(self.id());
        self.latest
            .as_ref()
            .filter(|p| self.is_done() && (self.may_fly(p) || p.lost & me != 0))
    }

    /// The newest proposal known.
    pub fn latest(&self) -> Option<&Proposal<V>> {
        self.latest.as_ref()
    }

    /// Rounds this vehicle took part in during the current step.
    pub fn rounds(&self) -> u8 {
        self.rounds_acted
    }

    /// Structure only: entries are checked against this vehicle's boxes when it
    /// acts (a sender may hold newer states, so boxes, than this vehicle).
    fn well_formed(&self, p: &Proposal<V>) -> bool {
        let n = usize::from(p.n);
        let u_max = self.dynamics.u_max();
        let ok = |u: &Vector2<f32>| u.iter().all(|c| c.is_finite() && c.abs() <= u_max);
        p.step == self.step
            && n == self.n()
            && usize::from(p.from) < self.n()
            && p.beta.is_finite()
            && p.beta > 0.0
            && self.dynamics.check(&p.state).is_ok()
            && p.controls
                .iter()
                .zip(&p.reference)
                .take(n)
                .all(|(c, r)| ok(c) && ok(r))
    }

    fn converged(&self, p: &Proposal<V>) -> bool {
        let n = self.n();
        let moved = head(&p.controls, n)
            .iter()
            .zip(&p.reference)
            .map(|(c, r)| (c - r).abs().max())
            .fold(0.0f32, f32::max);
        self.stopping_violation(&p.controls[..n]) <= self.config.eps && moved <= self.config.settle
    }

    fn act(
        &mut self,
        mut token: Proposal<V>,
        tick: u64,
        objective: &mut impl TeamObjective,
    ) -> Proposal<V> {
        for (c, b) in token.controls.iter_mut().zip(head(&self.boxes, self.n())) {
            *c = b.clamp(*c);
        }
        let wrapped = usize::from(token.from) >= self.id();
        let (round, beta, reference) = if wrapped {
            let agreed = self.staleness.stale == 0 && self.converged(&token);
            if token.round >= 1 && (token.round >= self.config.round_cap || agreed) {
                let mut controls = token.controls;
                if self.stopping_violation(head(&controls, self.n())) > self.config.eps {
                    // The cap came before feasibility: repair the plan for safety alone.
                    self.repair(&mut controls);
                }
                let done = Proposal {
                    from: self.id() as u8,
                    done: true,
                    controls,
                    state: self.team[self.id()],
                    stale: self.staleness.stale,
                    lost: self.staleness.lost,
                    ..token
                };
                self.latest = Some(done);
                self.phase = Phase::Done { since: tick };
                self.confirmed = bit(self.id());
                return done;
            }
            (
                token.round + 1,
                self.config.schedule.next(token.beta),
                token.controls,
            )
        } else {
            (token.round, token.beta, token.reference)
        };
        let mut controls = token.controls;
        match self.config.mode {
            Mode::Single => self.optimize_single(&mut controls, beta, objective),
            Mode::Pairwise => self.optimize_pairwise(&mut controls, beta, objective),
        }
        let out = Proposal {
            from: self.id() as u8,
            step: self.step,
            round,
            beta,
            done: false,
            n: self.n() as u8,
            controls,
            reference,
            state: self.team[self.id()],
            stale: self.staleness.stale,
            lost: self.staleness.lost,
        };
        self.rounds_acted = self.rounds_acted.saturating_add(1);
        self.latest = Some(out);
        self.copies[self.id()] = Some(controls);
        self.phase = Phase::Waiting { since: tick };
        out
    }
}
#[cfg(test)]
mod tests {
    use super::*;
    use crate::testkit::{dynamics, planner_config as config, square_team, Crowd};

    /// Runs one step over a perfect broadcast medium, with `dead` vehicles silent.
    /// Returns the agreed controls and the ticks it took.
    fn run(mode: Mode, team: &[Kinematics], dead: &[usize]) -> ([Vector2<f32>; 4], u64, [u8; 4]) {
        let n = team.len();
        let mut planners: [Planner<4>; 4] = core::array::from_fn(|i| {
            Planner::new(i.min(n - 1), n, config(mode), dynamics()).unwrap()
        });
        let goal = Vector2::new(8.0, 8.0);
        let mut obj = Crowd(goal);
        let mut queue: [Option<Proposal<4>>; 64] = [None; 64];
        let mut len = 0;
        for i in 0..n {
            if dead.contains(&i) {
                continue;
            }
            if let Some(p) = planners[i].begin(0, team, 0, &mut obj).unwrap() {
                queue[len] = Some(p);
                len += 1;
            }
        }
        for tick in 1..500u64 {
            let msgs = queue;
            let count = len;
            len = 0;
            for p in msgs[..count].iter().flatten() {
                for i in (0..n).filter(|i| !dead.contains(i) && *i != usize::from(p.from)) {
                    if let Some(out) = planners[i].on_proposal(p, tick, &mut obj) {
                        queue[len] = Some(out);
                        len += 1;
                    }
                }
            }
            for i in (0..n).filter(|i| !dead.contains(i)) {
                if let Some(out) = planners[i].poll(tick, &mut obj) {
                    queue[len] = Some(out);
                    len += 1;
                }
            }
            if (0..n)
                .filter(|i| !dead.contains(i))
                .all(|i| planners[i].is_done())
            {
                let mut u = [Vector2::zeros(); 4];
                let alive = (0..n).find(|j| !dead.contains(j)).unwrap();
                u[..n].copy_from_slice(&planners[alive].latest().unwrap().controls[..n]);
                for i in (0..n).filter(|i| !dead.contains(i)) {
                    assert_eq!(
                        planners[i].control(),
                        Some(u[i]),
                        "vehicle {i} applies the agreed control"
                    );
                }
                let rounds = core::array::from_fn(|i| planners[i].rounds());
                return (u, tick, rounds);
            }
        }
        panic!("planner did not finish");
    }

    #[test]
    fn team_converges_to_a_safe_agreed_plan() {
        let team = square_team();
        for mode in [Mode::Single, Mode::Pairwise] {
            let (u, _, _) = run(mode, &team, &[]);
            let p = Planner::<4>::new(0, 4, config(mode), dynamics()).unwrap();
            let mut q = p.clone();
            q.begin(0, &team, 0, &mut Crowd(Vector2::zeros())).unwrap();
            assert!(
                q.violation(&u) <= 0.05,
                "{mode:?}: violation {}",
                q.violation(&u)
            );
            for i in 0..4 {
                assert!(q.boxes[i].contains(&u[i]));
            }
        }
    }

    #[test]
    fn a_silent_vehicle_is_skipped_not_waited_for() {
        let team = square_team();
        for dead in [[1usize], [0], [3]] {
            let (u, ticks, rounds) = run(Mode::Single, &team, &dead);
            assert!(ticks < 200, "took {ticks} ticks");
            assert!(u.iter().all(|c| c.iter().all(|v| v.is_finite())));
            // Every live vehicle gets its turns: the one after the silent vehicle
            // is not starved by the one before it.
            for i in (0..4).filter(|i| !dead.contains(i)) {
                assert!(
                    rounds[i] >= 2,
                    "dead {dead:?}: vehicle {i} acted {} times",
                    rounds[i]
                );
            }
        }
    }

    #[test]
    fn rejects_bad_setup_and_ignores_malformed_proposals() {
        assert_eq!(
            Planner::<4>::new(4, 4, config(Mode::Single), dynamics()).unwrap_err(),
            PlanError::Team
        );
        assert_eq!(
            Planner::<4>::new(0, 5, config(Mode::Single), dynamics()).unwrap_err(),
            PlanError::Team
        );
        let bad = PlannerConfig {
            eps: f32::NAN,
            ..config(Mode::Single)
        };
        assert_eq!(
            Planner::<4>::new(0, 4, bad, dynamics()).unwrap_err(),
            PlanError::InvalidConfig
        );
        let mut p = Planner::<4>::new(1, 4, config(Mode::Single), dynamics()).unwrap();
        let mut obj = Crowd(Vector2::zeros());
        let mut team = square_team();
        team[2].position[0] = f32::NAN;
        assert!(matches!(
            p.begin(0, &team, 0, &mut obj),
            Err(PlanError::State(_))
        ));
        let team = square_team();
        assert_eq!(p.begin(0, &team, 0, &mut obj).unwrap(), None);
        let mut evil = *p.latest().unwrap();
        evil.from = 0;
        evil.round = 1;
        evil.controls[1] = Vector2::new(f32::NAN, 0.0);
        assert_eq!(p.on_proposal(&evil, 1, &mut obj), None);
        evil.controls[1] = Vector2::new(50.0, 0.0);
        assert_eq!(p.on_proposal(&evil, 1, &mut obj), None);
        evil.controls[1] = Vector2::zeros();
        evil.step = 9;
        assert_eq!(p.on_proposal(&evil, 1, &mut obj), None);
        evil.step = 0;
        assert!(
            p.on_proposal(&evil, 1, &mut obj).is_some(),
            "its predecessor's proposal: its turn"
        );
    }

    /// Vehicle 0's agreed plan of step 0 for the three vehicles of `team`.
    fn agreed_by_0(team: &[Kinematics], controls: [Vector2<f32>; 4], lost: u32) -> Proposal<4> {
        Proposal {
            from: 0,
            step: 0,
            round: 1,
            beta: 0.5,
            done: true,
            n: 3,
            controls,
            reference: controls,
            state: team[0],
            stale: 0,
            lost,
        }
    }

    /// A vehicle whose braking path is already inside a presumed-failed
    /// teammate's disc brakes, whatever the agreed plan says: that teammate may
    /// stand anywhere in the disc. Outside the disc it flies the plan.
    #[test]
    fn a_vehicle_inside_a_presumed_failed_teammates_disc_brakes() {
        let team = &square_team()[..3];
        let mut obj = Crowd(Vector2::new(8.0, 8.0));
        let mut controls = [Vector2::zeros(); 4];
        controls[1] = Vector2::new(0.5, 0.5);
        let plan = agreed_by_0(team, controls, 1 << 2);
        let lost = Staleness {
            stale: 0,
            lost: 1 << 2,
        };
        // One flight from rest: a disc of radius 1.41 m around (5, 9), 5.66 m
        // from vehicle 1. Five: a disc over most of the field.
        for (flights, flown) in [(1, controls[1]), (5, Vector2::zeros())] {
            let mut p = Planner::<4>::new(1, 3, config(Mode::Single), dynamics()).unwrap();
            p.set_flights(2, flights);
            p.begin_from(0, team, lost, 0, &mut obj).unwrap();
            assert_eq!(
                p.on_proposal(&plan, 1, &mut obj).map(|q| q.done),
                Some(true)
            );
            assert!(p.is_confirmed(), "{flights} flights");
            assert_eq!(p.flight_control(), Some(flown), "{flights} flights");
        }
    }

    /// The pin holds only where the teammate may be: inside its reach box (a
    /// point of the disc outside the box is not pinned), or braking into it;
    /// a vehicle's pin in a teammate's view outlives that vehicle's new state;
    /// and a pinned vehicle's pairs with the disc do not keep the team from
    /// agreeing.
    #[test]
    fn only_a_braking_path_through_the_reach_box_is_pinned() {
        let mut obj = Crowd(Vector2::new(8.0, 8.0));
        let lost = Staleness {
            stale: 0,
            lost: 1 << 2,
        };
        let at = |x: f32, y: f32, vy: f32| Kinematics {
            position: Vector2::new(x, y),
            velocity: Vector2::new(0.0, vy),
        };
        // Vehicle 2 at rest at (5, 9), one flight: box [4, 6] x [8, 10], disc
        // radius 1.41 m. (5, 10.3) is in the disc, not the box; (5, 13) moving
        // at -3 m/s brakes through (5, 11) to (5, 10), the box's edge.
        for (one, pinned) in [
            (at(5.0, 10.3, 0.0), false),
            (at(5.0, 9.5, 0.0), true),
            (at(5.0, 13.0, -3.0), true),
            (at(5.0, 13.0, -1.0), false),
        ] {
            let team = [at(12.0, 3.0, 0.0), one, at(5.0, 9.0, 0.0)];
            let mut p = Planner::<4>::new(1, 3, config(Mode::Single), dynamics()).unwrap();
            p.begin_from(0, &team, lost, 0, &mut obj).unwrap();
            assert_eq!(p.is_pinned(), pinned, "{one:?}");
            if pinned {
                let brake = dynamics().braking_control(&one);
                assert_eq!(
                    p.boxes[1],
                    ControlBox {
                        lo: brake,
                        hi: brake
                    }
                );
            }
            // Vehicle 0's view: the same pin, kept when 1's state comes in.
            let mut q = Planner::<4>::new(0, 3, config(Mode::Single), dynamics()).unwrap();
            q.begin_from(0, &team, lost, 0, &mut obj).unwrap();
            assert!(!q.is_pinned());
            assert_eq!(q.pinned, u32::from(pinned) << 1);
            let moved = at(5.0, 12.0, -2.0);
            q.observe(1, 0, &moved);
            if pinned {
                let brake = dynamics().braking_control(&moved);
                assert_eq!(
                    q.boxes[1],
                    ControlBox {
                        lo: brake,
                        hi: brake
                    }
                );
            }
            // The pinned pair does not hold the plan to the round cap: the
            // team's braking meets the constraint the planner checks.
            let brake: [Vector2<f32>; 3] =
                core::array::from_fn(|i| dynamics().braking_control(&team[i]));
            if pinned {
                assert_eq!(p.stopping_violation(&brake), 0.0, "{one:?}");
            }
        }
    }

    #[test]
    fn a_plan_that_drops_a_teammate_this_vehicle_hears_is_not_flown() {
        let team = &square_team()[..3];
        let mut obj = Crowd(Vector2::new(8.0, 8.0));
        let mut receiver = Planner::<4>::new(1, 3, config(Mode::Single), dynamics()).unwrap();
        // Vehicle 1 holds every state of this step, vehicle 2's included.
        assert_eq!(receiver.begin(0, team, 0, &mut obj).unwrap(), None);
        let mut controls = [Vector2::zeros(); 4];
        controls[1] = Vector2::new(0.5, 0.5);
        let plan = |lost: u32| agreed_by_0(team, controls, lost);
        // Vehicle 0 agreed a plan presuming vehicle 2 failed: vehicle 1 brakes
        // rather than fly around a stale vehicle 2, and does not confirm it, now
        // or on any later tick, so vehicle 0 does not fly it either.
        let mut r = receiver.clone();
        assert_eq!(r.on_proposal(&plan(1 << 2), 1, &mut obj), None);
        assert!(r.is_settled());
        let brake = dynamics().braking_control(&team[1]);
        assert_eq!(r.flight_control(), Some(brake));
        for tick in 2..40 {
            assert_eq!(r.poll(tick, &mut obj), None, "tick {tick}");
        }
        // The same plan presuming nobody failed flies once vehicle 2 holds it too.
        assert!(receiver.on_proposal(&plan(0), 1, &mut obj).is_some());
        assert!(!receiver.is_confirmed() && !receiver.is_settled());
        assert_eq!(receiver.flight_control(), Some(brake));
        let echo = Proposal {
            from: 2,
            state: team[2],
            ..plan(0)
        };
        assert_eq!(receiver.on_proposal(&echo, 2, &mut obj), None);
        assert!(receiver.is_confirmed());
        assert_eq!(receiver.flight_control(), Some(controls[1]));
    }
}
