//! MAVLink 2 to the autopilot over a byte stream (a UART on a flight computer,
//! UDP or a serial device on Linux): [`MavAutopilot`].
//!
//! The messages are the `mavlink` crate's (common dialect, serialized one message
//! type at a time, so only the messages used are linked); the framing around
//! them is read here, byte by byte, without blocking.
//!
//! **What the vehicle sends** (system id [`MavConfig::system_id`], the
//! autopilot's, as MAVLink gives a companion computer; component
//! [`MavConfig::component_id`], 191 = `MAV_COMP_ID_ONBOARD_COMPUTER`):
//!
//! - `HEARTBEAT` (id 0) every [`MavConfig::heartbeat_period_ms`]: type
//!   `MAV_TYPE_ONBOARD_CONTROLLER` (18), autopilot `MAV_AUTOPILOT_INVALID` (8),
//!   as a component that is not a flight controller must say; status
//!   `MAV_STATE_ACTIVE` (4), or `MAV_STATE_CRITICAL` (5) in a failsafe.
//! - `SET_POSITION_TARGET_LOCAL_NED` (id 84) per [`Setpoint`]: frame
//!   `MAV_FRAME_LOCAL_NED` (1), type mask [`POSITION_VELOCITY`] (0x0DC0:
//!   position and velocity used, acceleration, yaw and yaw rate ignored, the
//!   mask PX4's offboard mode and ArduPilot's guided mode document for a
//!   position + velocity target), `time_boot_ms` the vehicle's clock, addressed
//!   to the autopilot ([`MavConfig::system_id`], [`MavConfig::autopilot_component`]).
//! - `COMMAND_LONG` (id 76) `MAV_CMD_NAV_LAND` (21) for [`Autopilot::send_land`],
//!   parameters 4-7 NaN (current heading and position).
//!
//! **What it reads**: frames of the autopilot (that system and component) only.
//! `HEARTBEAT` marks the autopilot heard (its content is not decoded: an enum
//! value newer than the crate's must not hide a heartbeat); `LOCAL_POSITION_NED`
//! (id 32) becomes a [`Fix`] through the [`FieldFrame`]. Other messages are
//! skipped.
//!
//! **Framing** (mavlink.io, "Serialization"): `0xFD`, payload length,
//! incompatibility flags, compatibility flags, sequence, system, component,
//! 24-bit message id, payload (trailing zeros trimmed by the sender, restored
//! here), CRC-16/MCRF4XX over everything after `0xFD` and the message's
//! CRC_EXTRA, and a 13-byte signature when flag 0x01 is set. A frame with any
//! other incompatibility flag is refused, as the specification says. A bad
//! frame (unknown flag, CRC mismatch) costs only its first byte: the reader
//! looks for the next `0xFD` within it, so one damaged frame never hides the
//! good one after it. So does a message this link does not read (its
//! CRC_EXTRA is unknown here, so neither its CRC nor its length can be trusted). Signatures are not checked (signing is not configured).
//!
//! Invariants: the receive buffer holds one frame of at most
//! [`FRAME_MAX`] bytes; every byte sequence yields frames, counted rejections
//! or nothing, never a panic; a fix is finite; nothing blocks (a port that is
//! not ready gets [`AutopilotError::TxFull`] and nothing of the message; a
//! port that takes only part of it leaves a cut frame, which the far end's
//! parser drops, resynchronizing at the next start byte).

use super::{Autopilot, AutopilotError, FieldFrame, Fix, Setpoint, Status};
use crate::io::{write_whole, RxChunk, TxError};
use cosearch_core::vehicle::Kinematics;
use embedded_io::{Read, ReadReady, Write, WriteReady};
use mavlink::dialects::common::{
    MavAutopilot as AutopilotKind, MavCmd, MavFrame, MavModeFlag, MavState, MavType,
    PositionTargetTypemask, COMMAND_LONG_DATA, HEARTBEAT_DATA, LOCAL_POSITION_NED_DATA,
    SET_POSITION_TARGET_LOCAL_NED_DATA,
};
use mavlink::{MAVLinkV2MessageRaw, MavHeader, MavlinkVersion, MessageData};

/// The MAVLink 2 start byte.
pub const STX: u8 = 0xFD;
/// Header bytes after the start byte.
const HEADER: usize = 9;
/// Signature bytes of a signed frame.
const SIGNATURE: usize = 13;
/// The incompatibility flag of a signed frame, the only one MAVLink 2 defines.
const SIGNED: u8 = 0x01;
/// Largest frame: start byte, header, 255 bytes of payload, CRC, signature.
pub const FRAME_MAX: usize = 1 + HEADER + 255 + 2 + SIGNATURE;
/// `SET_POSITION_TARGET_LOCAL_NED` type mask: position and velocity, nothing
/// else (ignore bits of acceleration, yaw and yaw rate: 64 + 128 + 256 + 1024 +
/// 2048).
pub const POSITION_VELOCITY: u16 = 0x0DC0;
/// `MAV_COMP_ID_ONBOARD_COMPUTER`.
pub const ONBOARD_COMPUTER: u8 = 191;

/// The CRC_EXTRA of the messages the vehicle reads.
fn vehicle_extra(id: u32) -> Option<u8> {
    match id {
        HEARTBEAT_DATA::ID => Some(HEARTBEAT_DATA::EXTRA_CRC),
        LOCAL_POSITION_NED_DATA::ID => Some(LOCAL_POSITION_NED_DATA::EXTRA_CRC),
        _ => None,
    }
}

/// How the vehicle meets its autopilot on MAVLink.
#[derive(Debug, Clone, Copy, PartialEq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub struct MavConfig {
    /// The autopilot's system id, which the vehicle shares (usually 1).
    pub system_id: u8,
    /// The vehicle's component id ([`ONBOARD_COMPUTER`]).
    pub component_id: u8,
    /// The autopilot's component id (1, `MAV_COMP_ID_AUTOPILOT1`).
    pub autopilot_component: u8,
    /// The vehicle's heartbeat period, ms (MAVLink's 1 Hz: 1000).
    pub heartbeat_period_ms: u64,
    /// Where the field lies in the autopilot's local frame.
    pub frame: FieldFrame,
}

impl MavConfig {
    /// System 1, the onboard computer and autopilot 1, a 1 Hz heartbeat, the
    /// field at the local origin flown at `altitude_m`.
    pub const fn new(altitude_m: f32) -> Self {
        Self {
            system_id: 1,
            component_id: ONBOARD_COMPUTER,
            autopilot_component: 1,
            heartbeat_period_ms: 1000,
            frame: FieldFrame::at_origin(altitude_m),
        }
    }
}

/// What the link saw, since it was built.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub struct MavStats {
    /// Frames sent.
    pub sent: u32,
    /// Sends the port refused.
    pub tx_refused: u32,
    /// Good frames of the autopilot read.
    pub received: u32,
    /// Bytes outside any frame.
    pub junk: u32,
    /// Frames refused: CRC mismatch, unknown incompatibility flag.
    pub bad_frames: u32,
    /// Frames of other systems or components, or other messages: skipped.
    pub skipped: u32,
    /// Positions refused as non-finite.
    pub bad_fixes: u32,
}

/// MAVLink 2 on an embedded-io port (see the module docs).
#[derive(Debug)]
pub struct MavAutopilot<IO> {
    io: IO,
    config: MavConfig,
    rx: RxChunk<64>,
    deframer: Deframer,
    sequence: u8,
    status: Status,
    next_heartbeat_ms: u64,
    /// Landing commands sent (their confirmation field).
    land_sent: u8,
    inbox: Inbox,
    stats: MavStats,
}

/// What the vehicle took from its autopilot's frames.
#[derive(Debug, Default)]
struct Inbox {
    heard_ms: Option<u64>,
    fix: Option<Fix>,
    fixes: u32,
    received: u32,
    skipped: u32,
    bad_fixes: u32,
}

/// The frame length its header announces (`None` before the header is in).
fn frame_len(header: &[u8]) -> Option<usize> {
    let payload = usize::from(*header.get(1)?);
    let flags = *header.get(2)?;
    let signature = if flags & SIGNED != 0 { SIGNATURE } else { 0 };
    Some(1 + HEADER + payload + 2 + signature)
}

/// One frame whose CRC checked: who sent it, which message, its payload (as
/// sent: trailing zeros may be trimmed; the messages' `deser` restores them).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Frame<'a> {
    /// Sender's system id.
    pub system: u8,
    /// Sender's component id.
    pub component: u8,
    /// Message id.
    pub id: u32,
    /// Payload bytes.
    pub payload: &'a [u8],
}

/// What a [`Deframer`] refused, since it was built.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub struct DeframeStats {
    /// Bytes outside any frame.
    pub junk: u32,
    /// Frames refused: CRC mismatch, unknown incompatibility flag.
    pub bad_frames: u32,
    /// Frames of messages the reader does not know (no CRC_EXTRA): skipped.
    pub unknown: u32,
}

/// MAVLink 2 frames out of a byte stream, one byte at a time (module docs,
/// "Framing"), for whichever messages the caller knows the CRC_EXTRA of.
#[derive(Debug, Clone)]
pub struct Deframer {
    frame: [u8; FRAME_MAX],
    len: usize,
    stats: DeframeStats,
}

impl Default for Deframer {
    fn default() -> Self {
        Self::new()
    }
}

impl Deframer {
    /// An empty reader.
    pub const fn new() -> Self {
        Self {
            frame: [0; FRAME_MAX],
            len: 0,
            stats: DeframeStats {
                junk: 0,
                bad_frames: 0,
                unknown: 0,
            },
        }
    }

    /// Counters.
    pub fn stats(&self) -> DeframeStats {
        self.stats
    }

    /// Takes byte `b`; calls `on_frame` for each frame it completes whose CRC
    /// checks with `extra(id)` (messages without one are skipped).
    pub fn push(
        &mut self,
        b: u8,
        extra: impl Fn(u32) -> Option<u8>,
        mut on_frame: impl FnMut(Frame<'_>),
    ) {
        if self.len == 0 && b != STX {
            self.stats.junk = self.stats.junk.wrapping_add(1);
            return;
        }
        if let Some(slot) = self.frame.get_mut(self.len) {
            *slot = b;
            self.len += 1;
        }
        // Each round consumes at least one byte: bounded by the buffer.
        for _ in 0..=FRAME_MAX {
            if self.len >= 3 && self.frame[2] & !SIGNED != 0 {
                self.reject();
                continue;
            }
            let Some(n) = frame_len(self.frame.get(..self.len).unwrap_or(&[])) else {
                return;
            };
            if self.len < n {
                return;
            }
            let f = &self.frame;
            let payload_len = usize::from(f[1]);
            let id = u32::from_le_bytes([f[7], f[8], f[9], 0]);
            let Some(extra) = extra(id) else {
                // Unknown CRC_EXTRA: the frame cannot be checked, so its length
                // cannot be trusted either (a damaged header may announce one):
                // skip its start byte and look for the next, as for a bad CRC.
                self.stats.unknown = self.stats.unknown.wrapping_add(1);
                self.resync();
                continue;
            };
            let body = 1 + HEADER + payload_len;
            let crc = u16::from_le_bytes([f[body], f[body + 1]]);
            if mavlink::calculate_crc(&f[1..body], extra) != crc {
                self.reject();
                continue;
            }
            on_frame(Frame {
                system: f[5],
                component: f[6],
                id,
                payload: &f[1 + HEADER..body],
            });
            self.consume(n);
        }
    }

    /// Drops the first `n` bytes of the buffer.
    fn consume(&mut self, n: usize) {
        let len = self.len.min(FRAME_MAX);
        let n = n.min(len);
        if n < len {
            self.frame.copy_within(n..len, 0);
        }
        self.len = len - n;
    }

    /// Refuses the frame under assembly ([`Self::resync`]).
    fn reject(&mut self) {
        self.stats.bad_frames = self.stats.bad_frames.wrapping_add(1);
        self.resync();
    }

    /// Drops the first byte of the buffer and whatever precedes the next start
    /// byte (junk).
    fn resync(&mut self) {
        let len = self.len.min(FRAME_MAX);
        let rest = self.frame.get(1..len).unwrap_or(&[]);
        let from = rest.iter().position(|&c| c == STX).map_or(len, |i| i + 1);
        self.stats.junk = self.stats.junk.wrapping_add(from.saturating_sub(1) as u32);
        self.consume(from);
    }
}

impl Inbox {
    /// Handles one checked frame.
    fn take(&mut self, f: Frame<'_>, config: &MavConfig, now_ms: u64) {
        if f.system != config.system_id || f.component != config.autopilot_component {
            self.skipped = self.skipped.wrapping_add(1);
            return;
        }
        self.received = self.received.wrapping_add(1);
        if f.id == HEARTBEAT_DATA::ID {
            self.heard_ms = Some(now_ms);
            return;
        }
        let Ok(m) = LOCAL_POSITION_NED_DATA::deser(MavlinkVersion::V2, f.payload) else {
            self.bad_fixes = self.bad_fixes.wrapping_add(1);
            return;
        };
        let frame = config.frame;
        let k = Kinematics {
            position: frame.position_from_ned([m.x, m.y, m.z]).into(),
            velocity: frame.velocity_from_ned([m.vx, m.vy, m.vz]).into(),
        };
        if k.position
            .iter()
            .chain(k.velocity.iter())
            .all(|v| v.is_finite())
        {
            self.fix = Some(Fix {
                kinematics: k,
                received_ms: now_ms,
            });
            self.fixes = self.fixes.wrapping_add(1);
        } else {
            self.bad_fixes = self.bad_fixes.wrapping_add(1);
        }
    }
}

impl<IO> MavAutopilot<IO> {
    /// The link on `io`.
    pub fn new(io: IO, config: MavConfig) -> Self {
        Self {
            io,
            config,
            rx: RxChunk::new(),
            deframer: Deframer::new(),
            sequence: 0,
            status: Status::Active,
            next_heartbeat_ms: 0,
            land_sent: 0,
            inbox: Inbox::default(),
            stats: MavStats::default(),
        }
    }

    /// Counters.
    pub fn stats(&self) -> MavStats {
        let d = self.deframer.stats();
        MavStats {
            junk: d.junk,
            bad_frames: d.bad_frames,
            received: self.inbox.received,
            skipped: self.inbox.skipped.wrapping_add(d.unknown),
            bad_fixes: self.inbox.bad_fixes,
            ..self.stats
        }
    }

    /// The configuration.
    pub fn config(&self) -> &MavConfig {
        &self.config
    }

    /// The port.
    pub fn io_mut(&mut self) -> &mut IO {
        &mut self.io
    }

    fn header(&self) -> MavHeader {
        MavHeader {
            system_id: self.config.system_id.into(),
            component_id: self.config.component_id,
            sequence: self.sequence,
        }
    }
}

impl<IO: Write + WriteReady> MavAutopilot<IO> {
    /// Serializes `data` into one frame and writes it whole.
    fn send<D: MessageData>(&mut self, data: &D) -> Result<(), AutopilotError> {
        let mut raw = MAVLinkV2MessageRaw::new();
        raw.serialize_message_data(self.header(), data);
        match write_whole(&mut self.io, raw.raw_bytes()) {
            Ok(()) => {
                self.sequence = self.sequence.wrapping_add(1);
                self.stats.sent = self.stats.sent.wrapping_add(1);
                Ok(())
            }
            Err(e) => {
                self.stats.tx_refused = self.stats.tx_refused.wrapping_add(1);
                Err(match e {
                    TxError::Full => AutopilotError::TxFull,
                    TxError::Io(k) => AutopilotError::Io(k),
                })
            }
        }
    }

    fn send_heartbeat(&mut self) -> Result<(), AutopilotError> {
        let system_status = match self.status {
            Status::Active => MavState::MAV_STATE_ACTIVE,
            Status::Failsafe => MavState::MAV_STATE_CRITICAL,
        };
        self.send(&HEARTBEAT_DATA {
            custom_mode: 0,
            mavtype: MavType::MAV_TYPE_ONBOARD_CONTROLLER,
            autopilot: AutopilotKind::MAV_AUTOPILOT_INVALID,
            base_mode: MavModeFlag::empty(),
            system_status,
            mavlink_version: 3,
        })
    }
}

impl<IO: Read + ReadReady + Write + WriteReady> Autopilot for MavAutopilot<IO> {
    fn service(&mut self, now_ms: u64) -> Result<(), AutopilotError> {
        // At most eight frames' worth of bytes per call: bounded work, and
        // enough that a busy stream (an autopilot sending more than it is
        // asked for) cannot build a backlog that makes old fixes look fresh.
        for _ in 0..8 * FRAME_MAX {
            match self.rx.next(&mut self.io) {
                Ok(Some(b)) => {
                    let (inbox, config) = (&mut self.inbox, &self.config);
                    self.deframer
                        .push(b, vehicle_extra, |f| inbox.take(f, config, now_ms));
                }
                Ok(None) => break,
                Err(k) => return Err(AutopilotError::Io(k)),
            }
        }
        if now_ms >= self.next_heartbeat_ms {
            self.send_heartbeat()?;
            self.next_heartbeat_ms = now_ms.saturating_add(self.config.heartbeat_period_ms);
        }
        Ok(())
    }

    fn send_setpoint(&mut self, s: Setpoint, now_ms: u64) -> Result<(), AutopilotError> {
        if !s.is_finite() {
            return Err(AutopilotError::NotFinite);
        }
        let frame = self.config.frame;
        let [x, y, z] = frame.position_to_ned(s.position);
        let [vx, vy, vz] = frame.velocity_to_ned(s.velocity);
        self.send(&SET_POSITION_TARGET_LOCAL_NED_DATA {
            // The autopilot's time base is its own; ours wraps after 49 days.
            time_boot_ms: now_ms as u32,
            x,
            y,
            z,
            vx,
            vy,
            vz,
            afx: 0.0,
            afy: 0.0,
            afz: 0.0,
            yaw: 0.0,
            yaw_rate: 0.0,
            type_mask: PositionTargetTypemask::from_bits_retain(POSITION_VELOCITY),
            target_system: self.config.system_id,
            target_component: self.config.autopilot_component,
            coordinate_frame: MavFrame::MAV_FRAME_LOCAL_NED,
        })
    }

    fn send_land(&mut self, _now_ms: u64) -> Result<(), AutopilotError> {
        self.send(&COMMAND_LONG_DATA {
            param1: 0.0,
            param2: 0.0,
            param3: 0.0,
            param4: f32::NAN,
            param5: f32::NAN,
            param6: f32::NAN,
            param7: f32::NAN,
            command: MavCmd::MAV_CMD_NAV_LAND,
            target_system: self.config.system_id,
            target_component: self.config.autopilot_component,
            // Repeats of a command count up (MAVLink's command protocol).
            confirmation: self.land_sent,
        })?;
        self.land_sent = self.land_sent.saturating_add(1);
        Ok(())
    }

    fn fix(&self) -> Option<Fix> {
        self.inbox.fix
    }

    fn fixes(&self) -> u32 {
        self.inbox.fixes
    }

    fn heartbeat_ms(&self) -> Option<u64> {
        self.inbox.heard_ms
    }

    fn set_status(&mut self, status: Status) {
        self.status = status;
    }
}

/// Encodes `data` as one frame from `system`/`component` with `sequence`:
/// what an autopilot (or a test playing one) sends the vehicle.
pub fn encode<D: MessageData>(
    system: u8,
    component: u8,
    sequence: u8,
    data: &D,
) -> heapless::Vec<u8, FRAME_MAX> {
    let mut raw = MAVLinkV2MessageRaw::new();
    raw.serialize_message_data(
        MavHeader {
            system_id: system.into(),
            component_id: component,
            sequence,
        },
        data,
    );
    heapless::Vec::from_slice(raw.raw_bytes()).unwrap_or_default()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::testutil::ScriptIo;
    use cosearch_core::Rng;
    use nalgebra::Vector2;

    const AUTOPILOT: u8 = 1;

    fn link() -> MavAutopilot<ScriptIo> {
        MavAutopilot::new(ScriptIo::new(), MavConfig::new(2.0))
    }

    fn position(x: f32, y: f32, vx: f32, vy: f32) -> LOCAL_POSITION_NED_DATA {
        LOCAL_POSITION_NED_DATA {
            time_boot_ms: 1234,
            x,
            y,
            z: -2.0,
            vx,
            vy,
            vz: 0.0,
        }
    }

    fn heartbeat() -> HEARTBEAT_DATA {
        HEARTBEAT_DATA {
            mavtype: MavType::MAV_TYPE_QUADROTOR,
            autopilot: AutopilotKind::MAV_AUTOPILOT_PX4,
            ..HEARTBEAT_DATA::DEFAULT
        }
    }

    /// The frames in `bytes`: (message id, system, component, payload
    /// zero-filled to `len`), each checked for its CRC with `extra`.
    fn frames(bytes: &[u8], extra: impl Fn(u32) -> u8) -> Vec<(u32, u8, u8, Vec<u8>)> {
        let mut out = Vec::new();
        let mut i = 0;
        while i < bytes.len() {
            assert_eq!(bytes[i], STX, "frame start at {i}");
            let n = usize::from(bytes[i + 1]);
            let f = &bytes[i..i + 12 + n];
            let id = u32::from_le_bytes([f[7], f[8], f[9], 0]);
            let crc = u16::from_le_bytes([f[10 + n], f[11 + n]]);
            assert_eq!(mavlink::calculate_crc(&f[1..10 + n], extra(id)), crc);
            assert_eq!(f[2], 0, "unsigned, no other incompatibility flag");
            out.push((id, f[5], f[6], f[10..10 + n].to_vec()));
            i += 12 + n;
        }
        out
    }

    fn extra(id: u32) -> u8 {
        match id {
            0 => 50,
            76 => 152,
            84 => 143,
            other => panic!("unexpected message {other}"),
        }
    }

    #[test]
    fn sends_heartbeats_setpoints_and_landing_as_the_spec_lays_them_out() {
        let mut ap = link();
        ap.service(0).unwrap();
        ap.service(999).unwrap();
        let s = Setpoint {
            position: [3.0, 4.0],
            velocity: [0.5, -1.0],
        };
        ap.send_setpoint(s, 1500).unwrap();
        ap.set_status(Status::Failsafe);
        ap.service(1000).unwrap();
        ap.send_land(1001).unwrap();
        let got = frames(&ap.io_mut().tx, extra);
        let ids: Vec<u32> = got.iter().map(|f| f.0).collect();
        assert_eq!(ids, [0, 84, 0, 76]);
        for (_, system, component, _) in &got {
            assert_eq!((*system, *component), (1, ONBOARD_COMPUTER));
        }
        // HEARTBEAT: custom_mode u32, type, autopilot, base_mode, status, version.
        assert_eq!(&got[0].3[4..], &[18, 8, 0, 4, 3]);
        assert_eq!(&got[2].3[4..], &[18, 8, 0, 5, 3]);
        // SET_POSITION_TARGET_LOCAL_NED, 53 bytes before trimming.
        let mut p = got[1].3.clone();
        p.resize(53, 0);
        let f = |o: usize| f32::from_le_bytes(p[o..o + 4].try_into().unwrap());
        assert_eq!(u32::from_le_bytes(p[0..4].try_into().unwrap()), 1500);
        // Field (x east, y north) at the local origin: north 4, east 3, down -2.
        assert_eq!([f(4), f(8), f(12)], [4.0, 3.0, -2.0]);
        assert_eq!([f(16), f(20), f(24)], [-1.0, 0.5, 0.0]);
        assert_eq!(u16::from_le_bytes([p[48], p[49]]), POSITION_VELOCITY);
        assert_eq!(
            &p[50..53],
            &[1, 1, 1],
            "target system, component, LOCAL_NED"
        );
        // COMMAND_LONG: params, command 21 (NAV_LAND) at 28, targets.
        let mut c = got[3].3.clone();
        c.resize(33, 0);
        assert_eq!(u16::from_le_bytes([c[28], c[29]]), 21);
        assert_eq!(&c[30..32], &[1, 1]);
        // Sequence numbers count up per frame.
        let seqs: Vec<u8> = {
            let tx = &ap.io_mut().tx;
            let mut i = 0;
            let mut v = Vec::new();
            while i < tx.len() {
                v.push(tx[i + 4]);
                i += 12 + usize::from(tx[i + 1]);
            }
            v
        };
        assert_eq!(seqs, [0, 1, 2, 3]);
        assert_eq!(
            ap.send_setpoint(Setpoint::hold([f32::NAN, 0.0]), 0),
            Err(AutopilotError::NotFinite)
        );
    }

    #[test]
    fn reads_fixes_and_heartbeats_of_its_autopilot_only() {
        let mut ap = link();
        let mut bytes = Vec::new();
        bytes.extend(encode(AUTOPILOT, 1, 0, &heartbeat()));
        // Another system's and another component's positions are skipped.
        bytes.extend(encode(2, 1, 0, &position(9.0, 9.0, 0.0, 0.0)));
        bytes.extend(encode(AUTOPILOT, 190, 0, &position(9.0, 9.0, 0.0, 0.0)));
        // vz = 0 and the rest: the sender trims trailing zeros.
        bytes.extend(encode(AUTOPILOT, 1, 1, &position(7.0, 5.0, 0.25, 0.0)));
        ap.io_mut().feed(&bytes);
        ap.service(40).unwrap();
        assert_eq!(ap.heartbeat_ms(), Some(40));
        assert_eq!(ap.fixes(), 1);
        let fix = ap.fix().unwrap();
        assert_eq!(fix.received_ms, 40);
        // North 7, east 5: field (5, 7); velocity north 0.25.
        assert_eq!(fix.kinematics.position, Vector2::new(5.0, 7.0));
        assert_eq!(fix.kinematics.velocity, Vector2::new(0.0, 0.25));
        assert_eq!(ap.stats().skipped, 2);
        // A non-finite position is no fix.
        ap.io_mut().feed(&encode(
            AUTOPILOT,
            1,
            2,
            &position(f32::INFINITY, 0.0, 0.0, 0.0),
        ));
        ap.service(41).unwrap();
        assert_eq!((ap.fixes(), ap.stats().bad_fixes), (1, 1));
    }

    #[test]
    fn a_damaged_frame_costs_only_itself() {
        let good = encode(AUTOPILOT, 1, 0, &position(1.0, 2.0, 0.0, 0.0));
        let mut bad_crc = good.clone();
        let last = bad_crc.len() - 1;
        bad_crc[last] ^= 0x55;
        let mut bad_flag = good.clone();
        bad_flag[2] = 0x04;
        let mut stream = b"junk".to_vec();
        for b in [&bad_crc[..], &bad_flag, &good[..7], &good, &good] {
            stream.extend_from_slice(b);
        }
        // Byte by byte and all at once: the same two fixes.
        for chunk in [1, stream.len()] {
            let mut ap = link();
            for piece in stream.chunks(chunk) {
                ap.io_mut().feed(piece);
                ap.service(0).unwrap();
            }
            assert_eq!(ap.fixes(), 2, "chunks of {chunk}: {:?}", ap.stats());
            assert_eq!(
                ap.fix().unwrap().kinematics.position,
                Vector2::new(2.0, 1.0)
            );
            // The cut frame reads as a message of an unknown id (its length
            // byte is the next frame's start): skipped, not accepted.
            let st = ap.stats();
            assert!(
                st.bad_frames >= 2 && st.bad_frames + st.skipped >= 3,
                "{st:?}"
            );
        }
    }

    #[test]
    fn random_bytes_never_panic_and_never_make_a_fix() {
        let mut rng = Rng::new(84);
        let mut ap = link();
        for round in 0..2_000u64 {
            let n = (rng.next_u32() % 64) as usize;
            let mut bytes: Vec<u8> = (0..n).map(|_| rng.next_u32() as u8).collect();
            if round % 7 == 0 {
                bytes.push(STX);
            }
            ap.io_mut().feed(&bytes);
            ap.service(round).unwrap();
        }
        // A random frame passes the CRC with odds of 1 in 65 536 per try; the
        // message id must also be 32 and the system and component right.
        assert_eq!(ap.fixes(), 0, "{:?}", ap.stats());
        // The link still reads a good frame after all that.
        ap.io_mut().feed(&[0; FRAME_MAX]);
        ap.io_mut()
            .feed(&encode(AUTOPILOT, 1, 0, &position(1.0, 2.0, 0.0, 0.0)));
        for t in 0..4 {
            ap.service(3_000 + t).unwrap();
        }
        assert_eq!(ap.fixes(), 1);
    }
}
