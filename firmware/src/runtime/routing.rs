//! Message routing of the [`Vehicle`] runtime: what the link delivers is opened
//! ([`cosearch_core::seal::Opener`]), then goes to the agent now, is held for its
//! phase or the next step, or is ignored; what the agent says is sealed and goes
//! out, one slot per kind.
//!
//! Invariants: a peer's measurement of step t or earlier reaches the agent before
//! its fusion of step t or is held for step t + 1; a proposal reaches it only while
//! it plans that step; a query or sightings of step t, and an out notice of
//! step t or earlier, reach it at once; only the next step's messages are held, and none is dropped
//! unless [`HOLD`](super::HOLD) are already held (then [`VehicleError::Backlog`]);
//! a frame the opener or the agent rejects (a later step than the next, a
//! measurement already fused, ...) is counted by reason and changes nothing of
//! the agent; an authenticated frame two or more steps ahead (within
//! `MAX_REJOIN_STEPS`) also notes its sender's step, for the rejoin.

use super::{phases::State, Event, TeamAgent, Vehicle, VehicleError, RX_PER_POLL, SEALED_MAX};
use crate::autopilot::Autopilot;
use crate::bearing::BearingSource;
use crate::link::Link;
use crate::time::TimeBase;
use cosearch_core::agent::{AgentError, MAX_REJOIN_STEPS};
use cosearch_core::mask::{self, bit};
use cosearch_core::msg::{Heartbeat, Message};
use cosearch_core::seal::Reject;

impl<'a, A, B, L, P, T, const V: usize> Vehicle<'a, A, B, L, P, T, V>
where
    A: TeamAgent<V>,
    B: BearingSource,
    L: Link,
    P: Autopilot,
    T: TimeBase,
{
    /// Takes up to [`RX_PER_POLL`] frames and reports each problem. Bad frames
    /// do not stop it, so a flood of them only takes their share of each poll.
    pub(super) fn drain(&mut self, tick: u64) {
        for _ in 0..RX_PER_POLL {
            let frame = match self.link.recv() {
                Ok(None) => break,
                Ok(Some(frame)) => frame,
                Err(e) => {
                    self.stats.bad_frames = self.stats.bad_frames.saturating_add(1);
                    self.report(Err(VehicleError::Link(e)));
                    continue;
                }
            };
            // Out of the mission: the team's frames are read and dropped.
            if matches!(self.state, State::Failsafe { .. }) {
                continue;
            }
            let routed = match self.opener.open(frame) {
                Ok((m, _)) => {
                    self.stats.received = self.stats.received.saturating_add(1);
                    self.route(m, tick)
                }
                Err(why) => Err(VehicleError::Rejected(why)),
            };
            if let Err(e) = routed {
                self.report(Err(e));
            }
        }
    }

    /// Counts a rejection of the agent's as the opener's reasons; other agent
    /// errors pass through.
    fn refused(&mut self, e: AgentError) -> VehicleError {
        let Some(why) = e.rejection() else {
            return VehicleError::Agent(e);
        };
        self.opener.record(why);
        VehicleError::Rejected(why)
    }

    fn give(&mut self, m: &Message<V>, tick: u64) -> Result<Option<Message<V>>, VehicleError> {
        self.agent.receive(m, tick).map_err(|e| self.refused(e))
    }

    /// Sends a message to the agent now, holds it for later, or ignores it.
    fn route(&mut self, m: Message<V>, tick: u64) -> Result<(), VehicleError> {
        let from = usize::from(m.sender());
        let step = self.agent.step();
        if m.step() > step.saturating_add(1) {
            // Not used at this step, but a teammate this far ahead may be the
            // team's step to rejoin (`rejoin_target`).
            let plausible = m.step() - step <= MAX_REJOIN_STEPS;
            if let Some(a) = self.ahead.get_mut(from).filter(|_| plausible) {
                *a = (*a).max(m.step());
            }
            self.opener.record(Reject::Step);
            return Err(VehicleError::Rejected(Reject::Step));
        }
        let before_fusion = matches!(
            self.state,
            State::Idle | State::Navigate { .. } | State::Sense { .. } | State::Collect { .. }
        );
        match &m {
            Message::Measurement(x) => {
                if x.step <= step && before_fusion {
                    self.give(&m, tick)?;
                    if x.step == step {
                        self.heard |= bit(from);
                    }
                    Ok(())
                } else {
                    self.hold(m)
                }
            }
            Message::Heartbeat(h) => {
                if h.step == step {
                    self.heard |= bit(from);
                    Ok(())
                } else if h.step > step {
                    self.hold(m)
                } else {
                    Ok(())
                }
            }
            // Answered or learned from at once, in any phase of their step; the
            // sender is heard (a vehicle that rejoined refused its measurement).
            Message::Query(_) | Message::Sightings(_) => {
                if m.step() == step {
                    self.give(&m, tick)?;
                    self.heard |= bit(from);
                    if let Message::Query(q) = &m {
                        self.answer_about |= q.about;
                    }
                    Ok(())
                } else if m.step() > step {
                    self.hold(m)
                } else {
                    self.stats.stale = self.stats.stale.saturating_add(1);
                    Ok(())
                }
            }
            // Taken at once, in any phase, late ones too: the sender flies
            // nothing from its step on.
            Message::Out(o) => {
                if o.step > step {
                    return self.hold(m);
                }
                let known = self.reported_out & bit(from) != 0;
                self.give(&m, tick)?;
                self.reported_out |= bit(from);
                if o.step == step {
                    self.heard |= bit(from);
                }
                if !known {
                    self.report(Ok(Event::TeammateOut {
                        id: o.vehicle,
                        step: o.step,
                        position: [o.state[0], o.state[1]],
                        velocity: [o.state[2], o.state[3]],
                        landing: o.landing,
                    }));
                }
                Ok(())
            }
            Message::Proposal(_) => {
                let planning = matches!(self.state, State::Planning { .. });
                if m.step() < step {
                    self.stats.stale = self.stats.stale.saturating_add(1);
                    Ok(())
                } else if m.step() == step && planning {
                    let out = self.give(&m, tick)?;
                    self.queue_proposal(out);
                    Ok(())
                } else {
                    self.hold(m)
                }
            }
        }
    }

    fn hold(&mut self, m: Message<V>) -> Result<(), VehicleError> {
        self.held.push_back(m).map_err(|_| {
            self.stats.backlog = self.stats.backlog.saturating_add(1);
            VehicleError::Backlog
        })
    }

    /// Routes every held message again (those still early are held again).
    pub(super) fn replay(&mut self, tick: u64) {
        for _ in 0..self.held.len() {
            let Some(m) = self.held.pop_front() else {
                break;
            };
            if let Err(e) = self.route(m, tick) {
                self.report(Err(e));
            }
        }
    }

    pub(super) fn queue_proposal(&mut self, p: Option<Message<V>>) {
        if let Some(p) = p {
            if self.out_proposal.replace(p).is_some() {
                self.stats.superseded = self.stats.superseded.saturating_add(1);
            }
        }
    }

    /// Queues the step's measurement (or heartbeat) and, while the agent is
    /// blind to a silent teammate, its query ([`cosearch_core::agent::Agent::query`]).
    pub(super) fn queue_measurement(&mut self, m: Message<V>) {
        if self.out_measurement.replace(m).is_some() {
            self.stats.superseded = self.stats.superseded.saturating_add(1);
        }
        self.out_query = self.agent.query();
    }

    /// Seals and sends the queued measurement, the query, the sightings
    /// answering this step's queries, then the proposal.
    pub(super) fn flush(&mut self) -> Result<(), VehicleError> {
        let floor = self
            .epoch
            .saturating_add(self.clock.now_ms().saturating_mul(100));
        // Built when sent, so it holds what this vehicle knows now.
        let mut answer = match self.answer_about {
            0 => None,
            about => self.agent.sightings(about),
        };
        for slot in [
            &mut self.out_measurement,
            &mut self.out_query,
            &mut answer,
            &mut self.out_proposal,
        ] {
            if let Some(m) = slot.as_ref() {
                let mut buf = [0u8; SEALED_MAX];
                let frame = self
                    .sealer
                    .seal(m, floor, &mut buf)
                    .map_err(VehicleError::Seal)?;
                match self.link.send(frame) {
                    Ok(()) => {
                        *slot = None;
                        self.stats.sent = self.stats.sent.saturating_add(1);
                    }
                    Err(e) => {
                        self.stats.tx_refused = self.stats.tx_refused.saturating_add(1);
                        return Err(VehicleError::Link(e));
                    }
                }
            }
        }
        // Everything went out (an answer refused above is built again).
        self.answer_about = 0;
        Ok(())
    }

    /// The step to rejoin, if a quorum of teammates (half of them, rounded up)
    /// were heard at it or later, two or more steps ahead of this vehicle.
    pub(super) fn rejoin_target(&self) -> Option<u32> {
        let quorum = self.config.team.saturating_sub(1).div_ceil(2).max(1);
        // The latest step at least `quorum` teammates are at (V is small).
        let target = self
            .ahead
            .iter()
            .copied()
            .filter(|&c| self.ahead.iter().filter(|&&a| a >= c).count() >= quorum)
            .max()?;
        (target > self.agent.step().saturating_add(1)).then_some(target)
    }

    pub(super) fn all_heard(&self) -> bool {
        let team = mask::team(self.config.team);
        // Teammates presumed failed are not waited for: a dead vehicle would
        // cost every step its whole collection timeout.
        let need = team & !bit(self.agent.id()) & !self.agent.presumed_lost();
        // A vehicle blind to a silent teammate also waits for the answers to
        // its query, which would spare it standing down.
        self.heard & need == need && self.agent.blind_to() == 0
    }

    pub(super) fn heartbeat(&self) -> Message<V> {
        Message::Heartbeat(Heartbeat {
            vehicle: u8::try_from(self.agent.id()).unwrap_or(u8::MAX),
            step: self.agent.step(),
        })
    }
}
