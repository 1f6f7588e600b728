//! Message routing of the [`Vehicle`] runtime: what the link delivers goes to the
//! agent now, is held for its phase or step, or is ignored; what the agent says
//! goes out, one slot per kind.
//!
//! Invariants: a peer's measurement of step t or earlier reaches the agent before
//! its fusion of step t or is held for step t + 1; a proposal reaches it only while
//! it plans that step; nothing of a later step is dropped unless [`HOLD`] messages
//! are already held (then [`VehicleError::Backlog`], [`HOLD`](super::HOLD)); the own echoes are ignored.

use super::{bit, phases::State, TeamAgent, Vehicle, VehicleError, RX_PER_POLL};
use crate::bearing::BearingSource;
use crate::link::Link;
use crate::setpoint::SetpointSink;
use crate::time::TimeBase;
use cosearch_core::agent::AgentError;
use cosearch_core::msg::{Heartbeat, Message};

impl<'a, A, B, L, C, T, const V: usize> Vehicle<'a, A, B, L, C, T, V>
where
    A: TeamAgent<V>,
    B: BearingSource,
    L: Link,
    C: SetpointSink,
    T: TimeBase,
{
    /// Takes up to [`RX_PER_POLL`] messages; stops at the first bad one.
    pub(super) fn drain(&mut self, tick: u64) -> Result<(), VehicleError> {
        for _ in 0..RX_PER_POLL {
            match self.link.recv::<V>() {
                Ok(None) => return Ok(()),
                Ok(Some(m)) => {
                    self.stats.received = self.stats.received.saturating_add(1);
                    self.route(m, tick)?;
                }
                Err(e) => {
                    self.stats.bad_frames = self.stats.bad_frames.saturating_add(1);
                    return Err(VehicleError::Link(e));
                }
            }
        }
        Ok(())
    }

    /// Sends a message to the agent now, holds it for later, or ignores it.
    fn route(&mut self, m: Message<V>, tick: u64) -> Result<(), VehicleError> {
        let from = usize::from(m.sender());
        if from == self.agent.id() {
            return Ok(());
        }
        if from >= self.config.team {
            return Err(VehicleError::Agent(AgentError::UnknownVehicle));
        }
        let step = self.agent.step();
        let before_fusion = matches!(self.state, State::Sense { .. } | State::Collect { .. });
        match &m {
            Message::Measurement(x) => {
                if x.step <= step && before_fusion {
                    self.agent.receive(&m, tick).map_err(VehicleError::Agent)?;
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
            Message::Proposal(_) => {
                let planning = matches!(self.state, State::Planning { .. });
                let acted = matches!(self.state, State::Act { .. });
                if m.step() < step || (m.step() == step && acted) {
                    self.stats.stale = self.stats.stale.saturating_add(1);
                    Ok(())
                } else if m.step() == step && planning {
                    let out = self.agent.receive(&m, tick).map_err(VehicleError::Agent)?;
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

    pub(super) fn queue_measurement(&mut self, m: Message<V>) {
        if self.out_measurement.replace(m).is_some() {
            self.stats.superseded = self.stats.superseded.saturating_add(1);
        }
    }

    /// Sends the queued measurement, then the queued proposal.
    pub(super) fn flush(&mut self) -> Result<(), VehicleError> {
        for slot in [&mut self.out_measurement, &mut self.out_proposal] {
            if let Some(m) = slot.as_ref() {
                match self.link.send(m) {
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
        Ok(())
    }

    pub(super) fn all_heard(&self) -> bool {
        let team = (0..self.config.team).fold(0u32, |acc, i| acc | bit(i));
        let need = team & !bit(self.agent.id());
        self.heard & need == need
    }

    pub(super) fn heartbeat(&self) -> Message<V> {
        Message::Heartbeat(Heartbeat {
            vehicle: u8::try_from(self.agent.id()).unwrap_or(u8::MAX),
            step: self.agent.step(),
        })
    }
}
