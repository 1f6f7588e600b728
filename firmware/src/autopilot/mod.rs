//! The autopilot side of a vehicle: where each step's planned flight goes and
//! where the navigation solution comes from.
//!
//! A flight computer running cosearch sits beside an autopilot (PX4, ArduPilot)
//! that flies position and velocity setpoints and estimates where the vehicle
//! is. [`Autopilot`] is the runtime's view of it, in the field's frame:
//!
//! - [`Autopilot::send_setpoint`]: a position + velocity [`Setpoint`] at the
//!   configured altitude; the runtime streams one along the planned step
//!   (`runtime` module docs, "Flight");
//! - [`Autopilot::send_land`]: land where the vehicle is (a failsafe);
//! - [`Autopilot::fix`] and [`Autopilot::fixes`]: the newest navigation
//!   solution and how many have arrived, so the runtime can take the first one
//!   after a given moment;
//! - [`Autopilot::heartbeat_ms`]: when the autopilot was last heard;
//! - [`Autopilot::service`]: the bounded non-blocking work of the link (read what
//!   arrived, send the own heartbeat when due), called on every poll.
//!
//! Two implementations: [`MavAutopilot`] speaks MAVLink 2 on a serial port or
//! any embedded-io byte stream ([`mav`]); [`crate::sim::SimPlant`] is a perfect
//! in-process one for tests (its state is the last setpoint).
//!
//! The field's frame and the autopilot's local NED frame meet in one place,
//! [`FieldFrame`]: field x points east and y north, the field's origin lies at
//! `origin_ned` (north, east) in the autopilot's local frame, and the vehicle
//! flies at `altitude_m` above it (NED z = -altitude).
//!
//! Invariants: an implementation never blocks; a non-finite setpoint is refused
//! ([`AutopilotError::NotFinite`]) and never reaches the autopilot; a fix it
//! reports is finite.

pub mod mav;

pub use mav::{MavAutopilot, MavConfig, MavStats};

use core::fmt;
use cosearch_core::vehicle::Kinematics;
use embedded_io::ErrorKind;

/// A position + velocity setpoint in the field's frame: m and m/s.
#[derive(Debug, Clone, Copy, PartialEq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub struct Setpoint {
    /// Where to be, m.
    pub position: [f32; 2],
    /// The velocity there (the autopilot's feed-forward), m/s.
    pub velocity: [f32; 2],
}

impl Setpoint {
    /// Hold `position` at rest.
    pub const fn hold(position: [f32; 2]) -> Self {
        Self {
            position,
            velocity: [0.0; 2],
        }
    }

    /// Whether every component is finite.
    pub fn is_finite(&self) -> bool {
        self.position
            .iter()
            .chain(self.velocity.iter())
            .all(|v| v.is_finite())
    }
}

/// A navigation solution in the field's frame and when it arrived.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Fix {
    /// Position (m) and velocity (m/s).
    pub kinematics: Kinematics,
    /// The runtime's clock when it arrived, ms.
    pub received_ms: u64,
}

#[cfg(feature = "defmt")]
impl defmt::Format for Fix {
    fn format(&self, f: defmt::Formatter<'_>) {
        let (p, v) = (self.kinematics.position, self.kinematics.velocity);
        defmt::write!(
            f,
            "Fix {{ position: [{}, {}], velocity: [{}, {}], received_ms: {} }}",
            p[0],
            p[1],
            v[0],
            v[1],
            self.received_ms
        )
    }
}

/// What the vehicle tells its autopilot about itself (its MAVLink heartbeat).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub enum Status {
    /// Flying the mission.
    #[default]
    Active,
    /// In a failsafe: holding or landing, planning nothing.
    Failsafe,
}

/// Why an autopilot call failed.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub enum AutopilotError {
    /// A setpoint component is NaN or infinite.
    NotFinite,
    /// The port could not take the whole message.
    TxFull,
    /// The port failed.
    Io(ErrorKind),
}

impl fmt::Display for AutopilotError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Self::NotFinite => f.write_str("setpoint is not finite"),
            Self::TxFull => f.write_str("autopilot port cannot take the message"),
            Self::Io(k) => write!(f, "autopilot port: {k:?}"),
        }
    }
}

impl core::error::Error for AutopilotError {}

/// The runtime's view of the autopilot (see the module docs).
pub trait Autopilot {
    /// Reads what arrived and sends what is due; bounded, non-blocking work.
    fn service(&mut self, now_ms: u64) -> Result<(), AutopilotError>;
    /// Sends one position + velocity setpoint.
    fn send_setpoint(&mut self, s: Setpoint, now_ms: u64) -> Result<(), AutopilotError>;
    /// Commands a landing where the vehicle is.
    fn send_land(&mut self, now_ms: u64) -> Result<(), AutopilotError>;
    /// The newest navigation fix.
    fn fix(&self) -> Option<Fix>;
    /// Fixes received so far (wrapping): a change means a new one arrived.
    fn fixes(&self) -> u32;
    /// When the autopilot's heartbeat was last heard, ms (`None`: never).
    fn heartbeat_ms(&self) -> Option<u64>;
    /// What the vehicle's own heartbeat says from now on.
    fn set_status(&mut self, status: Status);
}

impl<P: Autopilot + ?Sized> Autopilot for &mut P {
    fn service(&mut self, now_ms: u64) -> Result<(), AutopilotError> {
        (**self).service(now_ms)
    }
    fn send_setpoint(&mut self, s: Setpoint, now_ms: u64) -> Result<(), AutopilotError> {
        (**self).send_setpoint(s, now_ms)
    }
    fn send_land(&mut self, now_ms: u64) -> Result<(), AutopilotError> {
        (**self).send_land(now_ms)
    }
    fn fix(&self) -> Option<Fix> {
        (**self).fix()
    }
    fn fixes(&self) -> u32 {
        (**self).fixes()
    }
    fn heartbeat_ms(&self) -> Option<u64> {
        (**self).heartbeat_ms()
    }
    fn set_status(&mut self, status: Status) {
        (**self).set_status(status)
    }
}

/// Where the field lies in the autopilot's local NED frame (module docs): the
/// one place the field's x/y and NED meet.
#[derive(Debug, Clone, Copy, PartialEq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub struct FieldFrame {
    /// The field's origin in local NED, m: `[north, east]`.
    pub origin_ned: [f32; 2],
    /// Flight altitude above the local origin, m (NED z = -altitude).
    pub altitude_m: f32,
}

impl FieldFrame {
    /// The field at the autopilot's local origin, flown at `altitude_m`.
    pub const fn at_origin(altitude_m: f32) -> Self {
        Self {
            origin_ned: [0.0; 2],
            altitude_m,
        }
    }

    /// Field position (x east, y north) to local NED `[n, e, d]`.
    pub fn position_to_ned(&self, p: [f32; 2]) -> [f32; 3] {
        [
            self.origin_ned[0] + p[1],
            self.origin_ned[1] + p[0],
            -self.altitude_m,
        ]
    }

    /// Field velocity to local NED `[vn, ve, vd]` (level flight).
    pub fn velocity_to_ned(&self, v: [f32; 2]) -> [f32; 3] {
        [v[1], v[0], 0.0]
    }

    /// Local NED position to the field (the height is dropped).
    pub fn position_from_ned(&self, ned: [f32; 3]) -> [f32; 2] {
        [ned[1] - self.origin_ned[1], ned[0] - self.origin_ned[0]]
    }

    /// Local NED velocity to the field (the vertical part is dropped).
    pub fn velocity_from_ned(&self, ned: [f32; 3]) -> [f32; 2] {
        [ned[1], ned[0]]
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_field_frame_is_east_north_and_round_trips() {
        let f = FieldFrame {
            origin_ned: [100.0, -20.0],
            altitude_m: 10.0,
        };
        // Field x is east, y north: (3, 4) is 4 m north and 3 m east of the origin.
        assert_eq!(f.position_to_ned([3.0, 4.0]), [104.0, -17.0, -10.0]);
        assert_eq!(f.velocity_to_ned([1.0, -2.0]), [-2.0, 1.0, 0.0]);
        assert_eq!(f.position_from_ned([104.0, -17.0, -10.0]), [3.0, 4.0]);
        assert_eq!(f.velocity_from_ned([-2.0, 1.0, 0.5]), [1.0, -2.0]);
        // At the origin the mapping is exact: every position (a -0 comes back
        // as 0) and every velocity, bit for bit.
        let o = FieldFrame::at_origin(2.0);
        for p in [[0.1, 7.0], [12.345_678, 99.999_99], [1e-30, 0.0]] {
            let back = o.position_from_ned(o.position_to_ned(p));
            assert_eq!(back.map(f32::to_bits), p.map(f32::to_bits));
        }
        assert_eq!(o.position_from_ned(o.position_to_ned([-0.0; 2])), [0.0; 2]);
        for v in [[0.1, -0.0], [-1.5, 2.25], [-0.0, 0.0]] {
            let back = o.velocity_from_ned(o.velocity_to_ned(v));
            assert_eq!(back.map(f32::to_bits), v.map(f32::to_bits));
        }
    }
}
