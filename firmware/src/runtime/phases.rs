//! The phase machine of the [`Vehicle`] runtime: sense, collect, plan, act (the
//! module docs of [`super`] give each phase's waits and retries).
//!
//! Invariants: each call does one bounded piece of one phase; every wait has a
//! deadline from the time base; the agent sees sense, fuse, plan, poll and advance
//! in that order, once per step (poll repeatedly).

use super::{bit, Event, Phase, TeamAgent, Vehicle, VehicleError};
use crate::bearing::{BearingError, BearingSource};
use crate::link::Link;
use crate::setpoint::SetpointSink;
use crate::time::TimeBase;
use cosearch_core::msg::Message;

#[derive(Debug, Clone, Copy, PartialEq)]
pub(super) enum State {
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
    Act {
        u: [f32; 2],
        agreed: bool,
        attempts: u8,
    },
}

impl State {
    pub(super) fn phase(&self) -> Phase {
        match self {
            Self::Sense { .. } => Phase::Sense,
            Self::Collect { .. } => Phase::Collect,
            Self::PlanStart | Self::Planning { .. } => Phase::Plan,
            Self::Act { .. } => Phase::Act,
        }
    }
}

impl<'a, A, B, L, C, T, const V: usize> Vehicle<'a, A, B, L, C, T, V>
where
    A: TeamAgent<V>,
    B: BearingSource,
    L: Link,
    C: SetpointSink,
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
            State::Sense {
                request: None,
                attempts,
            } => {
                if attempts == 0 {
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
                }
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
                    self.act(u, agreed && mismatched == 0, 0, tick)
                } else {
                    polled
                }
            }
            State::Act {
                u,
                agreed,
                attempts,
            } => self.act(u, agreed, attempts, tick),
        }
    }

    /// Jumps to the team's step `to`, between steps or abandoning the step under
    /// way (nothing of it was flown), from the navigation fix if one is held
    /// ([`Vehicle::set_navigation_fix`]); what was held for the old step is
    /// dropped (the agent would refuse it now).
    fn rejoin(&mut self, to: u32) -> Result<Event, VehicleError> {
        let from = self.agent.step();
        self.ahead = [0; V];
        self.agent.rejoin(to).map_err(VehicleError::Agent)?;
        if let Some(k) = self.nav_fix {
            if let Err(e) = self.agent.set_kinematics(k) {
                self.report(Err(VehicleError::Agent(e)));
            }
        }
        self.state = State::Sense {
            request: None,
            attempts: 0,
        };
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

    /// Writes the setpoint; on success (or the last failure) advances the agent.
    fn act(
        &mut self,
        u: [f32; 2],
        agreed: bool,
        attempts: u8,
        tick: u64,
    ) -> Result<Event, VehicleError> {
        let step = self.agent.step();
        let written = match self.setpoint.apply(step, u) {
            Ok(()) => true,
            Err(e) => {
                let attempts = attempts.saturating_add(1);
                if attempts < self.config.setpoint_attempts {
                    self.state = State::Act {
                        u,
                        agreed,
                        attempts,
                    };
                    return Err(VehicleError::Setpoint(e));
                }
                self.report(Err(VehicleError::Setpoint(e)));
                false
            }
        };
        let k = self.agent.advance(u.into());
        self.nav_fix = None;
        self.answer_about = 0;
        self.heard = 0;
        self.state = State::Sense {
            request: None,
            attempts: 0,
        };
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
