//! Wire messages between vehicles, with a bounded, versioned binary encoding.
//!
//! A frame is one version byte ([`WIRE_VERSION`]) followed by the postcard encoding
//! (varint integers, little-endian f32) of a [`Message`]: a measurement, a planner
//! proposal or a heartbeat, each carrying its sender and time step. A frame is at
//! most [`max_frame_len`] bytes for a team capacity V (the 4-vehicle proposal is
//! 106 bytes at most).
//!
//! The decoder is total: empty, truncated, oversized, trailing-garbage, wrong-version
//! and structurally invalid input (a sender id outside the team, a team size above
//! V, control vectors whose length is not the team size) each get a [`MsgError`].
//! Varints need not be minimal (postcard's rule), so one message can have several
//! valid frames: compare messages, never frames as bytes. It checks structure, not
//! physics: a non-finite measurement decodes, and the
//! filter rejects it at fusion; a proposal with controls beyond u_max decodes, and the
//! planner ignores it (one within u_max it clamps into its boxes).

use core::fmt;
use heapless::Vec;
use serde::{Deserialize, Serialize};

/// Version byte of the current encoding; bump on any change of the layout.
pub const WIRE_VERSION: u8 = 2;

/// Largest frame for team capacity V: version, tag, proposal header, two vectors
/// of V points, the sender's state and two masks (varints at their widest).
pub const fn max_frame_len(v: usize) -> usize {
    1 + 1 + (1 + 5 + 1 + 4 + 1 + 1) + 2 * (1 + 8 * v) + 16 + 2 * 5 + 16
}

/// Why a frame was not decoded (or not encoded).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub enum MsgError {
    /// No bytes.
    Empty,
    /// The version byte is not [`WIRE_VERSION`].
    Version(u8),
    /// The frame ends inside a message.
    Truncated,
    /// Longer than the largest valid frame, or bytes left after the message.
    Oversized,
    /// Bytes that are not a message (bad tag, bad varint, bad bool, ...).
    Malformed,
    /// A well-formed message with out-of-range content (ids, sizes).
    Invalid,
    /// The output buffer is too small to encode into.
    BufferTooSmall,
}

impl fmt::Display for MsgError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Self::Empty => f.write_str("empty frame"),
            Self::Version(v) => write!(f, "wire version {v}, expected {WIRE_VERSION}"),
            Self::Truncated => f.write_str("frame truncated"),
            Self::Oversized => f.write_str("frame longer than any message"),
            Self::Malformed => f.write_str("frame is not a message"),
            Self::Invalid => f.write_str("message content out of range"),
            Self::BufferTooSmall => f.write_str("output buffer too small"),
        }
    }
}

impl core::error::Error for MsgError {}

/// A bearing (or other scalar) measurement and the state it was taken from.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Measurement {
    /// Sender id.
    pub vehicle: u8,
    /// Time step.
    pub step: u32,
    /// Sender position when measuring.
    pub position: [f32; 2],
    /// Sender velocity (peers need it for the control boxes of the plan).
    pub velocity: [f32; 2],
    /// The measurement.
    pub z: f32,
}

/// "I am alive at this step" for failure detection.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub struct Heartbeat {
    /// Sender id.
    pub vehicle: u8,
    /// Time step.
    pub step: u32,
}

/// A planner proposal on the wire: the fields of `planner::Proposal`, its
/// per-vehicle arrays cut to the team's size (which the planner converts from and
/// to, `Proposal::from_wire`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ProposalWire<const V: usize> {
    /// Sender id.
    pub from: u8,
    /// Time step the proposal plans for.
    pub step: u32,
    /// Round of Algorithm 1.
    pub round: u8,
    /// beta of the round.
    pub beta: f32,
    /// Whether this is the agreed plan.
    pub done: bool,
    /// The team's controls, one per vehicle.
    pub controls: Vec<[f32; 2], V>,
    /// The controls at the start of the round, one per vehicle.
    pub reference: Vec<[f32; 2], V>,
    /// Sender position and velocity.
    pub state: [f32; 4],
    /// Mask of teammates whose states of this step the plan lacks.
    pub stale: u32,
    /// Mask of teammates the plan presumes failed.
    pub lost: u32,
}

/// Any message between vehicles, for a team of up to V.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub enum Message<const V: usize> {
    /// A measurement to fuse.
    Measurement(Measurement),
    /// A planner proposal.
    Proposal(ProposalWire<V>),
    /// A liveness beacon.
    Heartbeat(Heartbeat),
}

impl<const V: usize> ProposalWire<V> {
    /// Structure only: a team of at least one, both control vectors one entry per
    /// vehicle, the sender inside the team.
    pub fn is_well_formed(&self) -> bool {
        let n = self.controls.len();
        n > 0 && n == self.reference.len() && usize::from(self.from) < n
    }
}

impl<const V: usize> Message<V> {
    /// Sender id.
    pub fn sender(&self) -> u8 {
        match self {
            Self::Measurement(m) => m.vehicle,
            Self::Proposal(p) => p.from,
            Self::Heartbeat(h) => h.vehicle,
        }
    }

    /// Time step.
    pub fn step(&self) -> u32 {
        match self {
            Self::Measurement(m) => m.step,
            Self::Proposal(p) => p.step,
            Self::Heartbeat(h) => h.step,
        }
    }

    fn valid(&self) -> bool {
        let v = V.min(usize::from(u8::MAX));
        match self {
            Self::Proposal(p) => p.is_well_formed(),
            _ => usize::from(self.sender()) < v,
        }
    }

    /// Encodes into `buf`, returning the frame.
    pub fn encode<'b>(&self, buf: &'b mut [u8]) -> Result<&'b [u8], MsgError> {
        let (head, body) = buf.split_first_mut().ok_or(MsgError::BufferTooSmall)?;
        *head = WIRE_VERSION;
        let used = postcard::to_slice(self, body)
            .map_err(|_| MsgError::BufferTooSmall)?
            .len();
        // `used` bytes of `body`, which follows the version byte: always there.
        buf.get(..1 + used).ok_or(MsgError::BufferTooSmall)
    }

    /// Decodes one frame (see the module docs for what is rejected).
    pub fn decode(frame: &[u8]) -> Result<Self, MsgError> {
        let (&version, body) = frame.split_first().ok_or(MsgError::Empty)?;
        if version != WIRE_VERSION {
            return Err(MsgError::Version(version));
        }
        if frame.len() > max_frame_len(V) {
            return Err(MsgError::Oversized);
        }
        let (msg, rest): (Self, &[u8]) = postcard::take_from_bytes(body).map_err(|e| match e {
            postcard::Error::DeserializeUnexpectedEnd => MsgError::Truncated,
            _ => MsgError::Malformed,
        })?;
        if !rest.is_empty() {
            return Err(MsgError::Oversized);
        }
        if !msg.valid() {
            return Err(MsgError::Invalid);
        }
        Ok(msg)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn proposal() -> ProposalWire<4> {
        let vec = |xs: &[[f32; 2]]| Vec::from_slice(xs).unwrap();
        ProposalWire {
            from: 2,
            step: 7,
            round: 3,
            beta: 0.125,
            done: false,
            controls: vec(&[[1.0, -1.0], [0.5, 0.25], [0.0, 0.0], [-1.0, 1.0]]),
            reference: vec(&[[-0.1, 0.2]; 4]),
            state: [12.5, 3.0, -2.0, 0.5],
            stale: 0b1000,
            lost: 0b0001,
        }
    }

    #[test]
    fn round_trips_and_fits_the_bound() {
        let mut buf = [0u8; max_frame_len(4)];
        let msgs = [
            Message::<4>::Measurement(Measurement {
                vehicle: 1,
                step: u32::MAX,
                position: [5.0, 9.0],
                velocity: [-4.0, 4.0],
                z: f32::NAN,
            }),
            Message::Proposal(proposal()),
            Message::Heartbeat(Heartbeat {
                vehicle: 3,
                step: 0,
            }),
        ];
        for m in &msgs {
            let frame = m.encode(&mut buf).unwrap().to_vec_free();
            let back = Message::<4>::decode(&frame[..]).unwrap();
            match (m, &back) {
                (Message::Measurement(a), Message::Measurement(b)) => {
                    assert_eq!(a.z.to_bits(), b.z.to_bits());
                    assert_eq!(
                        (a.vehicle, a.step, a.position, a.velocity),
                        (b.vehicle, b.step, b.position, b.velocity)
                    );
                }
                _ => assert_eq!(m, &back),
            }
        }
        let frame_len = Message::<4>::Proposal(proposal())
            .encode(&mut buf)
            .unwrap()
            .len();
        assert!(frame_len <= 106, "{frame_len}");
        assert_eq!(
            Message::<4>::decode(&buf[..frame_len]).unwrap(),
            Message::Proposal(proposal())
        );
    }

    #[test]
    fn rejects_bad_frames() {
        let mut buf = [0u8; 128];
        let frame_len = Message::<4>::Proposal(proposal())
            .encode(&mut buf)
            .unwrap()
            .len();
        let frame = &buf[..frame_len];
        assert_eq!(Message::<4>::decode(&[]), Err(MsgError::Empty));
        assert_eq!(Message::<4>::decode(&[9, 0]), Err(MsgError::Version(9)));
        for cut in 1..frame_len {
            assert_eq!(
                Message::<4>::decode(&frame[..cut]),
                Err(MsgError::Truncated),
                "cut {cut}"
            );
        }
        let mut long = [0u8; 129];
        long[..frame_len].copy_from_slice(frame);
        assert_eq!(
            Message::<4>::decode(&long[..frame_len + 1]),
            Err(MsgError::Oversized)
        );
        assert_eq!(
            Message::<4>::decode(&[WIRE_VERSION, 7]),
            Err(MsgError::Malformed)
        );
        // A team of 4 cannot carry 2 controls from vehicle 3.
        let mut wire = proposal();
        wire.controls.truncate(2);
        wire.reference.truncate(2);
        wire.from = 3;
        let len = Message::Proposal(wire).encode(&mut buf).unwrap().len();
        assert_eq!(Message::<4>::decode(&buf[..len]), Err(MsgError::Invalid));
        let len = Message::<4>::Heartbeat(Heartbeat {
            vehicle: 4,
            step: 0,
        })
        .encode(&mut buf)
        .unwrap()
        .len();
        assert_eq!(Message::<4>::decode(&buf[..len]), Err(MsgError::Invalid));
        assert_eq!(
            Message::<4>::Heartbeat(Heartbeat {
                vehicle: 0,
                step: 0
            })
            .encode(&mut [0u8; 2]),
            Err(MsgError::BufferTooSmall)
        );
    }

    trait ToVecFree {
        fn to_vec_free(&self) -> heapless::Vec<u8, 256>;
    }
    impl ToVecFree for [u8] {
        fn to_vec_free(&self) -> heapless::Vec<u8, 256> {
            heapless::Vec::from_slice(self).unwrap()
        }
    }
}
