//! The phase machine of the [`Vehicle`] runtime: sense, collect, plan, act (the
//! module docs of [`super`] give each phase's waits and retries).
//!
//! Invariants: each call does one bounded piece of one phase; every wait has a
//! deadline from the time base; the agent sees sense, fuse, plan, poll and advance
//! in that order, once per step (poll repeatedly).

use super::flight::Flight;
use super::{Event, FailsafeAction, FailsafeReason, Phase, TeamAgent, Vehicle, VehicleError};
use crate::autopilot::Autopilot;
use crate::autopilot::{Fix, Setpoint, Status};
use crate::bearing::{BearingError, BearingSource};
use crate::link::Link;
use crate::time::TimeBase;
use cosearch_core::mask::bit;
use cosearch_core::math;
use cosearch_core::msg::{Message, Out};
use cosearch_core::vehicle::{Dynamics, Kinematics};

/// How often a landing command is repeated in a failsafe, ms.
const LAND_REPEAT_MS: u64 = 1000;
/// How often a vehicle in a failsafe repeats its out notice to the team, ms:
/// teammates that missed it, or rejoined since, hear it within this.
pub const OUT_REPEAT_MS: u64 = 1000;

/// `k` clamped into the field and the speed bound: the agent takes only
/// states its dynamics allow, and a fix just outside the field (inside the
/// fence margin) or just too fast (a lagging autopilot) is still the
/// vehicle's best position.
fn clamp_into(d: &Dynamics, k: Kinematics) -> Kinematics {
    let (lo, hi, v) = (d.field().lo(), d.field().hi(), d.v_max());
    let (p, w) = (k.position, k.velocity);
    Kinematics {
        position: [
            math::clamp(p.x, lo[0], hi[0]),
            math::clamp(p.y, lo[1], hi[1]),
        ]
        .into(),
        velocity: [math::clamp(w.x, -v, v), math::clamp(w.y, -v, v)].into(),
    }
}

#[derive(Debug, Clone, Copy, PartialEq)]
pub(super) enum State {
    /// Between steps: waiting for the next step's start.
    Idle,
    /// The step began at `since` (after the boundary setpoint, if `boundary`):
    /// waiting for its navigation fix, the first after `fixes`.
    Navigate {
        since: u64,
        fixes: u32,
        boundary: bool,
    },
    Sense {
        /// Request number and time of the outstanding request.
        request: Option<(u32, u64)>,
        attempts: u8,
    },
    Collect {
        since: u64,
    },
    /// Fused; planning starts on the next poll.
    PlanStart,
    Planning {
        since: u64,
    },
    /// Out of the mission (latched): holding at `hold` or landing, the next
    /// command due at `next_ms`; the next out notice, of step `since` and the
    /// state at its start, at `notice_ms`. `None`: left before any segment,
    /// so the first fix gives it.
    Failsafe {
        reason: FailsafeReason,
        hold: Option<[f32; 2]>,
        next_ms: u64,
        since: u32,
        state: Option<Kinematics>,
        notice_ms: u64,
    },
}

impl State {
    pub(super) fn phase(&self) -> Phase {
        match self {
            Self::Idle | Self::Navigate { .. } | Self::Sense { .. } => Phase::Sense,
            Self::Collect { .. } => Phase::Collect,
            Self::PlanStart | Self::Planning { .. } => Phase::Plan,
            Self::Failsafe { .. } => Phase::Failsafe,
        }
    }
}

impl<'a, A, B, L, P, T, const V: usize> Vehicle<'a, A, B, L, P, T, V>
where
    A: TeamAgent<V>,
    B: BearingSource,
    L: Link,
    P: Autopilot,
    T: TimeBase,
{
    /// One step of the phase machine.
    pub(super) fn step_phase(&mut self, now: u64, tick: u64) -> Result<Event, VehicleError> {
        let step = self.agent.step();
        if matches!(self.state, State::Collect { .. } | State::Planning { .. }) {
            // The team is two or more steps ahead: this step is moot.
            if let Some(to) = self.rejoin_target() {
                return self.rejoin(to);
            }
        }
        match self.state {
            State::Idle => {
                if let Some(to) = self.rejoin_target() {
                    return self.rejoin(to);
                }
                if !self.started && now < self.config.join_ms {
                    return Ok(Event::Waiting);
                }
                self.started = true;
                if now < self.next_step_at {
                    return Ok(Event::Waiting);
                }
                self.next_step_at = now.saturating_add(self.config.step_period_ms);
                self.step_start_ms = now;
                // The last step's end, exactly: where the model says the
                // vehicle is now, so a perfect autopilot's fix is the model.
                let fixes = self.autopilot.fixes();
                let boundary = self.flight.map(|f| f.end());
                self.state = State::Navigate {
                    since: now,
                    fixes,
                    boundary: boundary.is_some(),
                };
                match boundary {
                    Some(end) => self
                        .autopilot
                        .send_setpoint(end, now)
                        .map(|()| Event::Waiting)
                        .map_err(VehicleError::Autopilot),
                    None => Ok(Event::Waiting),
                }
            }
            State::Navigate {
                since,
                fixes,
                boundary,
            } => {
                let fresh = self.autopilot.fixes() != fixes;
                let newest = self.autopilot.fix();
                let age = |f: &Fix| now.saturating_sub(f.received_ms);
                let waited = now.saturating_sub(since) >= self.config.nav_wait_ms;
                // Without a boundary setpoint (the first step, after a rejoin)
                // a recent fix will do at once.
                let recent =
                    !boundary && newest.is_some_and(|f| age(&f) <= self.config.nav_wait_ms);
                if !(fresh || recent || waited) {
                    return Ok(Event::Waiting);
                }
                self.state = State::Sense {
                    request: None,
                    attempts: 0,
                };
                // A fix from before the boundary is where the vehicle was
                // during the last step: the model knows better.
                let usable =
                    newest.filter(|f| fresh || (!boundary && age(f) <= self.config.nav_wait_ms));
                self.navigate(step, usable, now)
            }
            State::Sense {
                request: None,
                attempts,
            } => {
                if attempts >= self.config.sensor_attempts {
                    self.queue_measurement(self.heartbeat());
                    self.state = State::Collect { since: now };
                    return Ok(Event::NoMeasurement { step });
                }
                let attempts = attempts.saturating_add(1);
                self.state = State::Sense {
                    request: None,
                    attempts,
                };
                let seq = self.bearing.request().map_err(|e| self.bearing_error(e))?;
                self.state = State::Sense {
                    request: Some((seq, now)),
                    attempts,
                };
                Ok(Event::Requested { step, seq })
            }
            State::Sense {
                request: Some((_, at)),
                attempts,
            } => match self.bearing.poll_reading() {
                Ok(Some(r)) => {
                    self.state = State::Collect { since: now };
                    match self.agent.sense(r.bearing) {
                        Ok(m) => {
                            self.queue_measurement(Message::Measurement(m));
                            Ok(Event::Sensed { step, z: r.bearing })
                        }
                        Err(e) => {
                            self.queue_measurement(self.heartbeat());
                            Err(VehicleError::Agent(e))
                        }
                    }
                }
                Ok(None) if now.saturating_sub(at) >= self.config.sensor_timeout_ms => {
                    self.state = State::Sense {
                        request: None,
                        attempts,
                    };
                    Err(self.bearing_error(BearingError::NoReply))
                }
                Ok(None) => Ok(Event::Waiting),
                // A late answer to an earlier request: keep waiting for ours.
                Err(BearingError::Stale) => Err(self.bearing_error(BearingError::Stale)),
                Err(e) => {
                    self.state = State::Sense {
                        request: None,
                        attempts,
                    };
                    Err(self.bearing_error(e))
                }
            },
            State::Collect { since } => {
                let timed_out = now.saturating_sub(since) >= self.config.collect_timeout_ms;
                if !(self.all_heard() || timed_out) {
                    return Ok(Event::Waiting);
                }
                let report = self.agent.fuse();
                self.state = State::PlanStart;
                let heard = (self.heard & !bit(self.agent.id())).count_ones();
                Ok(Event::Fused {
                    step,
                    heard: u8::try_from(heard).unwrap_or(u8::MAX),
                    timed_out: timed_out && !self.all_heard(),
                    report,
                })
            }
            State::PlanStart => {
                self.state = State::Planning { since: now };
                let begun = match self.agent.plan(tick) {
                    Ok(out) => {
                        self.queue_proposal(out);
                        Ok(Event::Planning { step })
                    }
                    Err(e) => Err(VehicleError::Agent(e)),
                };
                self.replay(tick);
                begun
            }
            State::Planning { since } => {
                // An agent error is reported, but never keeps the deadline from acting.
                let polled = match self.agent.poll(tick) {
                    Ok(out) => {
                        self.queue_proposal(out);
                        Ok(Event::Waiting)
                    }
                    Err(e) => Err(VehicleError::Agent(e)),
                };
                let settled = self.agent.is_planned();
                if settled || now.saturating_sub(since) >= self.config.plan_timeout_ms {
                    if !settled {
                        self.stats.plan_timeouts = self.stats.plan_timeouts.saturating_add(1);
                    }
                    // Settled is not flown: a vehicle standing down, or one a
                    // teammate's stand-down settled, brakes.
                    let agreed = self.agent.flies_agreed_plan();
                    let mismatched = self.opener.mismatched();
                    let control = if mismatched == 0 {
                        self.agent.control()
                    } else {
                        self.report(Err(VehicleError::ConfigMismatch(mismatched)));
                        Some(self.agent.braking_control())
                    };
                    // No control (no plan begun) or a non-finite one: brake, never coast.
                    let brake = self.agent.braking_control();
                    let u = control
                        .map(|c| [c[0], c[1]])
                        .filter(|c| c.iter().all(|x| x.is_finite()))
                        .unwrap_or([brake[0], brake[1]]);
                    if polled.is_err() {
                        self.report(polled);
                    }
                    self.act(u, agreed && mismatched == 0, now, tick)
                } else {
                    polled
                }
            }
            State::Failsafe {
                reason,
                hold,
                next_ms,
                since,
                state,
                notice_ms,
            } => {
                // Not yet known (left before any fix, as after a restart):
                // taken from the first fix.
                let fix = self.autopilot.fix().map(|f| f.kinematics);
                let dynamics = self.agent.dynamics();
                let hold = hold.or(fix.map(|k| [k.position[0], k.position[1]]));
                let state = state.or(fix.map(|k| clamp_into(&dynamics, k)));
                let landing = self.config.failsafe == FailsafeAction::Land;
                let mut notice_ms = notice_ms;
                if now >= notice_ms {
                    // With no state known yet (no fix since a restart), NaN:
                    // teammates mark it out and keep the state they last
                    // heard.
                    let k = state.map_or([f32::NAN; 4], |k| {
                        [k.position[0], k.position[1], k.velocity[0], k.velocity[1]]
                    });
                    // Sealed and sent by `flush`, in the measurement's slot.
                    self.out_measurement = Some(Message::Out(Out {
                        vehicle: u8::try_from(self.agent.id()).unwrap_or(u8::MAX),
                        step: since,
                        state: k,
                        landing,
                    }));
                    notice_ms = now.saturating_add(OUT_REPEAT_MS);
                }
                let due = now >= next_ms;
                let sent = match (due, self.config.failsafe, hold) {
                    (true, FailsafeAction::Hold, Some(at)) => Some((
                        self.autopilot.send_setpoint(Setpoint::hold(at), now),
                        self.config.stream_ms,
                    )),
                    (true, FailsafeAction::Land, _) => {
                        Some((self.autopilot.send_land(now), LAND_REPEAT_MS))
                    }
                    _ => None,
                };
                let next_ms = sent
                    .as_ref()
                    .map_or(next_ms, |(_, period)| now.saturating_add((*period).max(1)));
                self.state = State::Failsafe {
                    reason,
                    hold,
                    next_ms,
                    since,
                    state,
                    notice_ms,
                };
                match sent {
                    Some((Err(e), _)) => Err(VehicleError::Autopilot(e)),
                    _ => Ok(Event::Waiting),
                }
            }
        }
    }

    /// Takes the step's navigation fix (`None`: none usable, the model
    /// carries on): outside the geofence, a failsafe; else, clamped into the
    /// field and the speed bound, the agent's state if it differs from the
    /// model. Then the braking segment is what the autopilot flies until the
    /// plan is known.
    fn navigate(&mut self, step: u32, fix: Option<Fix>, now: u64) -> Result<Event, VehicleError> {
        let model = self.agent.kinematics();
        let dynamics = self.agent.dynamics();
        let mut offset_m = 0.0;
        match fix {
            Some(f) if !self.inside_fence(&f.kinematics) => {
                return Ok(self.enter_failsafe(FailsafeReason::Geofence, now));
            }
            Some(f) => {
                let k = clamp_into(&dynamics, f.kinematics);
                offset_m = (k.position - model.position).norm();
                // Equal is kept, not set: a perfect autopilot changes no bit.
                if k != model {
                    if let Err(e) = self.agent.set_kinematics(k) {
                        self.report(Err(VehicleError::Agent(e)));
                    }
                }
            }
            None => self.stats.nav_misses = self.stats.nav_misses.saturating_add(1),
        }
        let k = self.agent.kinematics();
        self.segment_start = Some((step, k));
        self.flight = Some(Flight::braking(&k, &dynamics, self.step_start_ms));
        Ok(Event::Navigated {
            step,
            fresh: fix.is_some(),
            offset_m,
        })
    }

    /// Whether `k` lies in the field grown by the fence margin.
    pub(super) fn inside_fence(&self, k: &Kinematics) -> bool {
        let field = *self.agent.dynamics().field();
        let m = self.config.fence_margin_m;
        (0..2).all(|a| {
            let p = k.position[a];
            p >= field.lo()[a] - m && p <= field.hi()[a] + m
        })
    }

    /// Leaves the mission for good: plans nothing, sends the team only its out
    /// notice (every [`OUT_REPEAT_MS`]), tells the autopilot (its heartbeat's
    /// status) and holds where the newest fix put the vehicle, or lands.
    pub(super) fn enter_failsafe(&mut self, reason: FailsafeReason, now: u64) -> Event {
        let step = self.agent.step();
        // A fix older than a step's wait for one no longer says where the
        // vehicle is (its navigation failed): hold where its segment is now.
        let fresh = self
            .autopilot
            .fix()
            .filter(|f| now.saturating_sub(f.received_ms) <= self.config.nav_wait_ms);
        let hold = match (fresh, self.flight) {
            (Some(f), _) => Some(f.kinematics.position),
            (None, Some(f)) => Some(f.at(now, self.config.step_period_ms).position.into()),
            // Before the first step (or just restarted): the first fix's.
            (None, None) => None,
        };
        let (since, state) = match self.segment_start {
            Some((s, k)) => (s, Some(k)),
            None => (step, None),
        };
        self.autopilot.set_status(Status::Failsafe);
        self.state = State::Failsafe {
            reason,
            hold: hold.map(|p| [p[0], p[1]]),
            next_ms: now,
            since,
            state,
            notice_ms: now,
        };
        self.flight = None;
        self.held.clear();
        self.out_measurement = None;
        self.out_query = None;
        self.answer_about = 0;
        self.out_proposal = None;
        Event::Failsafe { step, reason }
    }

    /// Jumps to the team's step `to`, between steps or abandoning the step under
    /// way (nothing of it was flown); the next step's navigation fix then
    /// replaces the braked model. What was held for the old step is dropped
    /// (the agent would refuse it now).
    fn rejoin(&mut self, to: u32) -> Result<Event, VehicleError> {
        let from = self.agent.step();
        self.ahead = [0; V];
        self.agent.rejoin(to).map_err(VehicleError::Agent)?;
        // The step's navigation fix replaces the braked model before it senses.
        self.state = State::Idle;
        self.flight = None;
        self.segment_start = None;
        self.started = true;
        self.heard = 0;
        self.held.clear();
        self.out_measurement = None;
        self.out_query = None;
        self.answer_about = 0;
        self.out_proposal = None;
        self.stats.rejoins = self.stats.rejoins.saturating_add(1);
        Ok(Event::Rejoined { from, to })
    }

    fn bearing_error(&mut self, e: BearingError) -> VehicleError {
        self.stats.bearing_errors = self.stats.bearing_errors.saturating_add(1);
        VehicleError::Bearing(e)
    }

    /// Advances the agent by `u` and flies the step: its segment becomes the
    /// autopilot's setpoint stream, starting now.
    fn act(
        &mut self,
        u: [f32; 2],
        agreed: bool,
        now: u64,
        tick: u64,
    ) -> Result<Event, VehicleError> {
        let step = self.agent.step();
        let from = self.agent.kinematics();
        let k = self.agent.advance(u.into());
        if self.config.step_period_ms > 0 && now > self.next_step_at {
            self.stats.late_steps = self.stats.late_steps.saturating_add(1);
        }
        let flight = Flight::planned(&from, &k, self.step_start_ms);
        self.flight = Some(flight);
        let setpoint = self.setpoint_of(&flight, now);
        self.next_stream_ms = now.saturating_add(self.config.stream_ms);
        let written = match self.autopilot.send_setpoint(setpoint, now) {
            Ok(()) => true,
            Err(e) => {
                // The stream retries; the next fix tells where the vehicle went.
                self.report(Err(VehicleError::Autopilot(e)));
                false
            }
        };
        self.answer_about = 0;
        self.heard = 0;
        self.state = State::Idle;
        self.replay(tick);
        Ok(Event::Advanced {
            step,
            u,
            agreed,
            written,
            position: [k.position[0], k.position[1]],
        })
    }
}
