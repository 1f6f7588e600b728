//! The proposal of Algorithm 1, passed from vehicle to vehicle, its wire form
//! ([`ProposalWire`]), and the masks of teammates whose states a plan lacks.
//!
//! Invariants: a proposal from the wire has `1 <= n <= V` entries and a sender
//! inside its team ([`Proposal::from_wire`]); a mask bit i is vehicle i, and bits
//! of vehicles outside a team of 32 do not exist (they read 0).

use crate::mask::bit;
use crate::msg::ProposalWire;
use crate::vehicle::Kinematics;
use nalgebra::Vector2;

/// A proposal passed along the order (one per turn).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Proposal<const V: usize> {
    /// Sender's id.
    pub from: u8,
    /// Time step this proposal plans for.
    pub step: u32,
    /// Round of Algorithm 1 (0 is the initial solution).
    pub round: u8,
    /// Current beta.
    pub beta: f32,
    /// Whether this is the agreed final solution.
    pub done: bool,
    /// Team size n (entries `0..n` of the arrays are meaningful).
    pub n: u8,
    /// The team controls (single mode: each vehicle's latest; pairwise: the sender's copy).
    pub controls: [Vector2<f32>; V],
    /// The controls at the start of this round, for the settle test.
    pub reference: [Vector2<f32>; V],
    /// The sender's own state this step (exact: peers adopt it).
    pub state: Kinematics,
    /// Vehicles whose state this step the proposal's author did not hold when it
    /// planned (bit i: vehicle i), apart from those in `lost` (a re-broadcast
    /// agreed plan keeps the masks of the vehicle that agreed it).
    pub stale: u32,
    /// Vehicles the author presumed failed: not heard for [`LOST_AFTER`] steps.
    pub lost: u32,
}

impl<const V: usize> Proposal<V> {
    /// Whether vehicle `id` may fly its entry: an agreed plan made from every
    /// teammate's state of this step (presumed-failed ones aside), `id`'s included.
    pub fn flyable_by(&self, id: usize) -> bool {
        self.done && self.stale == 0 && self.lost & bit(id) == 0
    }

    /// Whether `other` is the same agreed plan for a team of `n` (whoever sent it).
    pub(super) fn same_plan(&self, other: &Self, n: usize) -> bool {
        self.round == other.round
            && self.stale == other.stale
            && self.lost == other.lost
            && self.controls[..n] == other.controls[..n]
    }

    /// Ordering key: the agreed (done) solution is newest; then later rounds, then
    /// later positions in the order.
    pub(super) fn key(&self) -> (bool, u8, u8) {
        (self.done, self.round, self.from)
    }
}

/// Steps without a state from a teammate after which an agent presumes it failed
/// ([`Staleness::lost`]): it stays in the plan at its last known state, but no
/// longer keeps the team from agreeing (a silent vehicle cannot stall everyone's
/// plan for ever).
pub const LOST_AFTER: u32 = 2;

/// Which teammates' states a plan starts from are not this step's: `stale` (still
/// expected) and `lost` (presumed failed, [`LOST_AFTER`]); bit i is vehicle i.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub struct Staleness {
    /// States older than this step, of vehicles still expected.
    pub stale: u32,
    /// States of vehicles presumed failed.
    pub lost: u32,
}

impl<const V: usize> From<&Proposal<V>> for ProposalWire<V> {
    fn from(p: &Proposal<V>) -> Self {
        let n = usize::from(p.n).min(V);
        let pack = |xs: &[Vector2<f32>; V]| {
            let mut v = heapless::Vec::new();
            for x in &xs[..n] {
                // n <= V entries: every push fits (`collect` would panic if not).
                let _ = v.push([x[0], x[1]]);
            }
            v
        };
        Self {
            from: p.from,
            step: p.step,
            round: p.round,
            beta: p.beta,
            done: p.done,
            controls: pack(&p.controls),
            reference: pack(&p.reference),
            state: [
                p.state.position[0],
                p.state.position[1],
                p.state.velocity[0],
                p.state.velocity[1],
            ],
            stale: p.stale,
            lost: p.lost,
        }
    }
}

impl<const V: usize> Proposal<V> {
    /// The proposal a frame carries; `None` if it is not well formed
    /// ([`ProposalWire::is_well_formed`]).
    pub fn from_wire(w: &ProposalWire<V>) -> Option<Self> {
        if !w.is_well_formed() {
            return None;
        }
        let unpack = |xs: &heapless::Vec<[f32; 2], V>| {
            let mut out = [Vector2::zeros(); V];
            for (o, x) in out.iter_mut().zip(xs) {
                *o = Vector2::new(x[0], x[1]);
            }
            out
        };
        Some(Self {
            from: w.from,
            step: w.step,
            round: w.round,
            beta: w.beta,
            done: w.done,
            n: w.controls.len() as u8,
            controls: unpack(&w.controls),
            reference: unpack(&w.reference),
            state: Kinematics {
                position: Vector2::new(w.state[0], w.state[1]),
                velocity: Vector2::new(w.state[2], w.state[3]),
            },
            stale: w.stale,
            lost: w.lost,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::msg::Message;

    fn proposal() -> Proposal<4> {
        Proposal {
            from: 2,
            step: 7,
            round: 3,
            beta: 0.125,
            done: false,
            n: 4,
            controls: [
                Vector2::new(1.0, -1.0),
                Vector2::new(0.5, 0.25),
                Vector2::zeros(),
                Vector2::new(-1.0, 1.0),
            ],
            reference: [Vector2::new(-0.1, 0.2); 4],
            state: Kinematics {
                position: Vector2::new(12.5, 3.0),
                velocity: Vector2::new(-2.0, 0.5),
            },
            stale: 0b1000,
            lost: 0b0001,
        }
    }

    #[test]
    fn a_proposal_crosses_the_wire_unchanged() {
        let mut buf = [0u8; crate::msg::max_frame_len(4)];
        let frame = Message::Proposal(ProposalWire::from(&proposal()))
            .encode(&mut buf)
            .unwrap();
        let Ok(Message::Proposal(w)) = Message::<4>::decode(frame) else {
            panic!("a proposal frame decodes to a proposal");
        };
        assert_eq!(Proposal::from_wire(&w), Some(proposal()));
        // A team of 2 sent by vehicle 3 is not a proposal.
        let mut short = proposal();
        short.n = 2;
        let wire = ProposalWire {
            from: 3,
            ..ProposalWire::from(&short)
        };
        assert_eq!(Proposal::from_wire(&wire), None);
    }
}
