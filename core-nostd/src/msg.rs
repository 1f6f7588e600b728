//! Wire messages between vehicles, with a bounded, versioned binary encoding.
//!
//! A frame is one version byte ([`WIRE_VERSION`]) followed by the postcard encoding
//! (varint integers, little-endian f32) of a [`Message`]: a measurement, a planner
//! proposal, a heartbeat, a query and its answer about teammates' last known
//! states (what a vehicle that rejoined asks, [`Query`], [`Sightings`]), or a
//! vehicle's notice that it left the mission ([`Out`]), each carrying its sender
//! and time step. A frame is at most [`max_frame_len`] bytes
//! for a team capacity V (the 4-vehicle proposal is 106 bytes at most).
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
pub const WIRE_VERSION: u8 = 4;

/// Largest frame for team capacity V, varints at their widest: the proposal
/// (version, tag, header, two vectors of V points, the sender's state and two
/// masks) or the sightings (version, tag, sender, step, V entries of an id, a
/// step, a state, an optional step and a flag), whichever is longer.
pub const fn max_frame_len(v: usize) -> usize {
    let proposal = 1 + 1 + (1 + 5 + 1 + 4 + 1 + 1) + 2 * (1 + 8 * v) + 16 + 2 * 5 + 16;
    let sightings = 1 + 1 + 1 + 5 + 1 + v * (1 + 5 + 16 + 1 + 5 + 1);
    if proposal > sightings {
        proposal
    } else {
        sightings
    }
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

/// "Where were these teammates last heard?": sent each step by a vehicle that
/// jumped to its team's step ([`crate::agent::Agent::rejoin`]) while it presumes
/// failed a teammate it has not heard since the jump; sent again, standing
/// down, when it still is at planning time.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub struct Query {
    /// Sender id.
    pub vehicle: u8,
    /// Time step.
    pub step: u32,
    /// The teammates asked about (bit per id).
    pub about: u32,
    /// The sender plans nothing this step and confirms no plan: teammates
    /// that hear it need not wait for it.
    pub standing_down: bool,
}

/// One teammate's last known state, as the sender holds it.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Sighting {
    /// The teammate's id.
    pub about: u8,
    /// The step its state was heard at.
    pub heard: u32,
    /// Its position and velocity then.
    pub state: [f32; 4],
    /// The last step the sender knows a plan in flight that flew it, if any:
    /// what the stopping disc of a silent vehicle is grown by.
    pub flown_until: Option<u32>,
    /// Whether the sender heard it leave the mission ([`Out`]).
    pub out: bool,
}

/// The answer to a [`Query`]: the sender's sightings of the teammates asked
/// about whose states it has witnessed (heard since its own last jump, or
/// learned from a witness).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Sightings<const V: usize> {
    /// Sender id.
    pub vehicle: u8,
    /// Time step.
    pub step: u32,
    /// At most one sighting per teammate.
    pub seen: Vec<Sighting, V>,
}

/// "I am out of the mission for good": what a vehicle in a failsafe (its
/// autopilot holding or landing it) broadcasts, again and again while it runs.
/// `state` is its state at the start of `step`, the step whose segment it was
/// flying (or braking from) when it left: from there it flies at most that
/// segment's remainder, then brakes and holds or lands. Teammates stop
/// waiting for it at once and plan around it as presumed failed from that
/// state, as for a silent teammate last heard then.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Out {
    /// Sender id.
    pub vehicle: u8,
    /// The step it left the mission in.
    pub step: u32,
    /// Its position and velocity at that step's start (NaN when it knows
    /// none: it left before any navigation fix, as after a restart).
    pub state: [f32; 4],
    /// Whether it is landing (else it holds where it stopped).
    pub landing: bool,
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
    /// A question about teammates' last known states.
    Query(Query),
    /// The answer to a query.
    Sightings(Sightings<V>),
    /// The sender left the mission.
    Out(Out),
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
            Self::Query(q) => q.vehicle,
            Self::Sightings(s) => s.vehicle,
            Self::Out(o) => o.vehicle,
        }
    }

    /// Time step.
    pub fn step(&self) -> u32 {
        match self {
            Self::Measurement(m) => m.step,
            Self::Proposal(p) => p.step,
            Self::Heartbeat(h) => h.step,
            Self::Query(q) => q.step,
            Self::Sightings(s) => s.step,
            Self::Out(o) => o.step,
        }
    }

    fn valid(&self) -> bool {
        let v = V.min(usize::from(u8::MAX));
        let sender = usize::from(self.sender()) < v;
        match self {
            Self::Proposal(p) => p.is_well_formed(),
            // Teammates within the capacity, each at most once.
            Self::Sightings(s) => {
                let mut ids = 0u32;
                sender
                    && s.seen.iter().all(|x| {
                        let b = 1u32.checked_shl(u32::from(x.about)).unwrap_or(0);
                        let fresh = usize::from(x.about) < v && ids & b == 0;
                        ids |= b;
                        fresh
                    })
            }
            _ => sender,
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
            Message::Query(Query {
                vehicle: 2,
                step: 9,
                about: 0b1010,
                standing_down: true,
            }),
            Message::Sightings(sightings(&[0, 1, 3])),
            Message::Out(Out {
                vehicle: 1,
                step: 12,
                state: [3.0, 4.0, -0.5, 0.25],
                landing: true,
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
        // Sightings of all four at their widest fit the bound.
        let widest = Message::<4>::Sightings(sightings(&[0, 1, 2, 3]));
        assert!(widest.encode(&mut buf).unwrap().len() <= max_frame_len(4));
    }

    /// Sightings from vehicle 2 of `ids`, every varint at its widest.
    fn sightings(ids: &[u8]) -> Sightings<4> {
        let mut seen = Vec::new();
        for &about in ids {
            let x = Sighting {
                about,
                heard: u32::MAX,
                state: [1.5, -2.0, 0.25, 0.0],
                flown_until: Some(u32::MAX),
                out: true,
            };
            seen.push(x).unwrap();
        }
        Sightings {
            vehicle: 2,
            step: u32::MAX,
            seen,
        }
    }

    #[test]
    fn sightings_name_each_teammate_once_within_the_team() {
        let mut buf = [0u8; max_frame_len(4)];
        for (ids, ok) in [(&[0u8, 3][..], true), (&[1, 1], false), (&[4], false)] {
            let len = Message::<4>::Sightings(sightings(ids))
                .encode(&mut buf)
                .unwrap()
                .len();
            let decoded = Message::<4>::decode(&buf[..len]);
            assert_eq!(decoded.is_ok(), ok, "{ids:?}: {decoded:?}");
            if !ok {
                assert_eq!(decoded, Err(MsgError::Invalid));
            }
        }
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
