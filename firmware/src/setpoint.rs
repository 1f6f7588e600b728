//! Control-setpoint output: where each step's agreed control `u_t` goes.
//!
//! [`SetpointSink`] is the runtime's view of the actuator side. Two
//! implementations:
//!
//! - [`SerialSetpoint`]: one NMEA-style line per step on a serial port (to an
//!   autopilot or a logger), `$CTL,<step>,<ux>,<uy>*hh\r\n` with the framing of
//!   [`crate::line`]: `step` decimal u32, `ux` `uy` the control in m/s^2, each
//!   the shortest decimal that reads back as the same f32 (plain between 1e-4 and
//!   1e7, with an exponent outside), so the far end flies exactly the control the
//!   vehicle's model applies (`$CTL,3,0.5,-1*73\r\n`; -0 is written as 0);
//!   [`parse_setpoint`] reads one, for the autopilot's side and simulators;
//! - [`PwmSetpoint`]: two embedded-hal PWM channels, duty
//!   `round((u / u_max + 1) / 2 * max_duty)` per axis, saturating at the ends
//!   (zero control is the middle duty).
//!
//! Invariants: a non-finite control is refused ([`SetpointError::NotFinite`])
//! and never reaches the actuator; a line goes out whole or the write reports
//! [`SetpointError::TxFull`]; no allocation, no blocking (the line is written only
//! if the port is ready, and never flushed).

use crate::decimal::parse_f32;
use crate::decimal::Shortest;
use crate::io::{write_whole, TxError};
use crate::line::{self, LINE_MAX};
use core::fmt;
use embedded_hal::pwm::{Error as _, SetDutyCycle};
use embedded_io::{ErrorKind, Write, WriteReady};

/// Name field of a setpoint line.
pub const SETPOINT: &str = "CTL";

/// Why a setpoint was not written.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub enum SetpointError {
    /// A control component is NaN or infinite.
    NotFinite,
    /// The line does not fit its buffer (not for a finite control in a
    /// [`LINE_MAX`] line).
    OutOfRange,
    /// The serial port failed.
    Io(ErrorKind),
    /// The port could not take the whole line.
    TxFull,
    /// A PWM channel failed.
    Pwm(embedded_hal::pwm::ErrorKind),
    /// The sink's configuration is invalid (e.g. a non-positive `u_max`).
    Config,
    /// A line read is not a setpoint ([`parse_setpoint`]).
    Malformed,
}

impl fmt::Display for SetpointError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Self::NotFinite => f.write_str("setpoint is not finite"),
            Self::OutOfRange => f.write_str("setpoint too large to write"),
            Self::Io(k) => write!(f, "setpoint port: {k:?}"),
            Self::TxFull => f.write_str("setpoint port cannot take the line"),
            Self::Pwm(k) => write!(f, "setpoint pwm: {k:?}"),
            Self::Config => f.write_str("setpoint sink misconfigured"),
            Self::Malformed => f.write_str("not a setpoint line"),
        }
    }
}

impl core::error::Error for SetpointError {}

/// Where the runtime writes each step's control.
pub trait SetpointSink {
    /// Applies control `u` (m/s^2 per axis) for time step `step`.
    fn apply(&mut self, step: u32, u: [f32; 2]) -> Result<(), SetpointError>;
}

impl<C: SetpointSink + ?Sized> SetpointSink for &mut C {
    fn apply(&mut self, step: u32, u: [f32; 2]) -> Result<(), SetpointError> {
        (**self).apply(step, u)
    }
}

fn check(u: [f32; 2]) -> Result<[f32; 2], SetpointError> {
    if u.iter().all(|c| c.is_finite()) {
        // `+ 0.0` turns -0.0 into 0.0, so zero is always written the same way.
        Ok([u[0] + 0.0, u[1] + 0.0])
    } else {
        Err(SetpointError::NotFinite)
    }
}

/// Writes the setpoint line for `step` and `u` into `out`.
pub fn format_setpoint<const C: usize>(
    out: &mut heapless::String<C>,
    step: u32,
    u: [f32; 2],
) -> Result<(), SetpointError> {
    let [x, y] = check(u)?;
    line::sentence(
        out,
        format_args!("{SETPOINT},{step},{},{}", Shortest(x), Shortest(y)),
    )
    .map_err(|_| SetpointError::OutOfRange)
}

/// Reads a setpoint line (without CR LF): its step and control. `Err(Malformed)`
/// for anything else, `Err(NotFinite)` for a non-finite control.
pub fn parse_setpoint(line: &[u8]) -> Result<(u32, [f32; 2]), SetpointError> {
    let body = line::verify(line).map_err(|_| SetpointError::Malformed)?;
    let [name, step, x, y] = line::fields::<4>(body).ok_or(SetpointError::Malformed)?;
    if name != SETPOINT {
        return Err(SetpointError::Malformed);
    }
    let step = step.parse().map_err(|_| SetpointError::Malformed)?;
    let num = |t: &str| parse_f32(t.as_bytes()).ok_or(SetpointError::Malformed);
    let u = [num(x)?, num(y)?];
    check(u).map(|u| (step, u))
}

/// Setpoint lines on a serial port (see the module docs).
#[derive(Debug)]
pub struct SerialSetpoint<W> {
    io: W,
}

impl<W> SerialSetpoint<W> {
    /// Takes ownership of the port.
    pub fn new(io: W) -> Self {
        Self { io }
    }

    /// Gives the port back.
    pub fn release(self) -> W {
        self.io
    }

    /// The port.
    pub fn io_mut(&mut self) -> &mut W {
        &mut self.io
    }
}

impl<W: Write + WriteReady> SetpointSink for SerialSetpoint<W> {
    fn apply(&mut self, step: u32, u: [f32; 2]) -> Result<(), SetpointError> {
        let mut out = heapless::String::<LINE_MAX>::new();
        format_setpoint(&mut out, step, u)?;
        write_whole(&mut self.io, out.as_bytes()).map_err(|e| match e {
            TxError::Full => SetpointError::TxFull,
            TxError::Io(k) => SetpointError::Io(k),
        })
    }
}

/// The control as two PWM duty cycles (see the module docs).
#[derive(Debug)]
pub struct PwmSetpoint<X, Y> {
    x: X,
    y: Y,
    u_max: f32,
}

impl<X: SetDutyCycle, Y: SetDutyCycle> PwmSetpoint<X, Y> {
    /// Channels for the x and y axes, full scale at `|u| = u_max` (finite, > 0).
    pub fn new(x: X, y: Y, u_max: f32) -> Result<Self, SetpointError> {
        if u_max.is_finite() && u_max > 0.0 {
            Ok(Self { x, y, u_max })
        } else {
            Err(SetpointError::Config)
        }
    }

    /// Gives the channels back.
    pub fn release(self) -> (X, Y) {
        (self.x, self.y)
    }

    /// The duty for control component `u` on a channel of `max` full duty.
    pub fn duty(u: f32, u_max: f32, max: u16) -> u16 {
        let frac = ((u / u_max + 1.0) * 0.5).clamp(0.0, 1.0);
        // In [0, max] by the clamp; `as` saturates anyway.
        (frac * f32::from(max) + 0.5) as u16
    }
}

impl<X: SetDutyCycle, Y: SetDutyCycle> SetpointSink for PwmSetpoint<X, Y> {
    fn apply(&mut self, _step: u32, u: [f32; 2]) -> Result<(), SetpointError> {
        let [ux, uy] = check(u)?;
        let dx = Self::duty(ux, self.u_max, self.x.max_duty_cycle());
        let dy = Self::duty(uy, self.u_max, self.y.max_duty_cycle());
        self.x
            .set_duty_cycle(dx)
            .map_err(|e| SetpointError::Pwm(e.kind()))?;
        self.y
            .set_duty_cycle(dy)
            .map_err(|e| SetpointError::Pwm(e.kind()))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::testutil::ScriptIo;
    use embedded_hal_mock::eh1::pwm::{Mock as PwmMock, Transaction as P};
    use embedded_hal_mock::eh1::MockError;

    #[test]
    fn setpoint_lines_are_byte_exact() {
        let mut s = SerialSetpoint::new(ScriptIo::new());
        s.apply(3, [0.5, -1.0]).unwrap();
        s.apply(0, [-0.0, 0.0]).unwrap();
        let tx = s.release().tx;
        let text = String::from_utf8(tx).unwrap();
        assert_eq!(text, "$CTL,3,0.5,-1*73\r\n$CTL,0,0,0*47\r\n");
    }

    #[test]
    fn every_finite_control_reads_back_bit_for_bit() {
        let mut bits = 0x9E37_79B9u32;
        let mut tried = 0;
        let mut out = heapless::String::<LINE_MAX>::new();
        for k in 0..20_000u32 {
            // Every exponent, random mantissas; extremes and subnormals included.
            bits = bits.wrapping_mul(1_664_525).wrapping_add(1_013_904_223);
            let x = match k {
                0 => f32::MAX,
                1 => -f32::MIN_POSITIVE,
                2 => f32::from_bits(1),
                _ => f32::from_bits(bits),
            };
            if !x.is_finite() {
                continue;
            }
            tried += 1;
            format_setpoint(&mut out, u32::MAX, [x, -x]).unwrap();
            let line = out.trim_end().as_bytes();
            let (step, u) = parse_setpoint(line).unwrap();
            assert_eq!(step, u32::MAX);
            assert_eq!(
                [u[0].to_bits(), u[1].to_bits()],
                [x + 0.0, -x + 0.0].map(f32::to_bits),
                "{out}"
            );
        }
        assert!(tried > 19_000);
        for bad in [
            &b"$CTL,1,0.5*00"[..],
            b"$CTL,1,nan,0*00",
            b"$BRQ,1*5C",
            b"garbage",
        ] {
            assert!(parse_setpoint(bad).is_err(), "{bad:?}");
        }
    }

    #[test]
    fn bad_controls_and_full_ports_are_typed_errors() {
        let mut s = SerialSetpoint::new(ScriptIo::new());
        assert_eq!(s.apply(1, [f32::NAN, 0.0]), Err(SetpointError::NotFinite));
        assert_eq!(
            s.apply(1, [0.0, f32::INFINITY]),
            Err(SetpointError::NotFinite)
        );
        s.io_mut().tx_room = Some(4);
        assert_eq!(s.apply(1, [0.0, 0.0]), Err(SetpointError::TxFull));
        s.io_mut().tx_room = None;
        s.io_mut().fail = true;
        assert_eq!(
            s.apply(1, [0.0, 0.0]),
            Err(SetpointError::Io(ErrorKind::Other))
        );
        assert_eq!(s.release().tx, b"$CTL");
    }

    #[test]
    fn pwm_setpoint_maps_the_control_box_onto_the_duty_range() {
        let script = [
            P::max_duty_cycle(1000),
            P::set_duty_cycle(750),
            P::max_duty_cycle(1000),
            P::set_duty_cycle(0),
        ];
        let mut x = PwmMock::new(&script[..2]);
        let mut y = PwmMock::new(&script[2..]);
        let mut p = PwmSetpoint::new(x.clone(), y.clone(), 1.0).unwrap();
        p.apply(0, [0.5, -3.0]).unwrap();
        assert_eq!(p.apply(0, [f32::NAN, 0.0]), Err(SetpointError::NotFinite));
        drop(p.release());
        x.done();
        y.done();

        let mut x = PwmMock::new(&[
            P::max_duty_cycle(100),
            P::set_duty_cycle(50).with_error(MockError::Io(std::io::ErrorKind::Other)),
        ]);
        let mut y = PwmMock::new(&[P::max_duty_cycle(100)]);
        let mut p = PwmSetpoint::new(x.clone(), y.clone(), 2.0).unwrap();
        assert_eq!(
            p.apply(0, [0.0, 0.0]),
            Err(SetpointError::Pwm(embedded_hal::pwm::ErrorKind::Other))
        );
        drop(p.release());
        x.done();
        y.done();
        let (mut x, mut y) = (PwmMock::new(&[]), PwmMock::new(&[]));
        assert_eq!(
            PwmSetpoint::new(x.clone(), y.clone(), 0.0).err(),
            Some(SetpointError::Config)
        );
        x.done();
        y.done();
    }
}
