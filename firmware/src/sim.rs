//! Simulated devices, so the real drivers and runtime run without hardware (host
//! tests, or several vehicles on one MCU under QEMU).
//!
//! - [`SimBearing`]: the far end of the bearing protocol ([`crate::bearing`]) as an
//!   `embedded_io` serial device. Each `$BRQ,<seq>` request is answered with
//!   `$BRG,<seq>,<z>` where `z` is drawn with core's sensor model
//!   ([`Sensor::sample`]) from the vehicle's true position to the target, with a
//!   seeded [`Rng`]. [`SimBearing::inject_reply`] replaces the next answer with raw
//!   bytes (fault injection).
//! - [`SimPlant`]: a [`SetpointSink`] that moves the true state with core's
//!   dynamics, so the next bearing is taken where the vehicle went.
//!
//! Both share the vehicle's true state through a `Cell<Kinematics>`.
//!
//! Invariants: deterministic from the seed and the request sequence; bounded
//! buffers (a request arriving while [`SIM_TX`] bytes of replies are still unread is
//! dropped, as a real sensor's would be); requests that do not parse get no answer.

use crate::bearing::{format_reply, parse_request};
use crate::line::{Feed, LineBuffer, LINE_MAX};
use crate::setpoint::{SetpointError, SetpointSink};
use core::cell::Cell;
use core::convert::Infallible;
use cosearch_core::vehicle::{Dynamics, Kinematics};
use cosearch_core::{Rng, Sensor, State};
use embedded_io::{ErrorType, Read, ReadReady, Write, WriteReady};

/// Reply bytes a [`SimBearing`] buffers.
pub const SIM_TX: usize = 2 * LINE_MAX;

/// A simulated bearing sensor on a serial port (see the module docs).
pub struct SimBearing<'a, S> {
    sensor: S,
    target: State<2>,
    truth: &'a Cell<Kinematics>,
    rng: Rng,
    line: LineBuffer<LINE_MAX>,
    out: heapless::Deque<u8, SIM_TX>,
    inject: Option<&'a [u8]>,
    answered: u32,
}

impl<'a, S: Sensor> SimBearing<'a, S> {
    /// A sensor with model `sensor` on the vehicle whose true state is `truth`,
    /// looking at a target at `target`, with noise seed `seed`.
    pub fn new(sensor: S, target: [f32; 2], truth: &'a Cell<Kinematics>, seed: u64) -> Self {
        Self {
            sensor,
            target: State::<2>::new(target[0], target[1]),
            truth,
            rng: Rng::new(seed),
            line: LineBuffer::new(),
            out: heapless::Deque::new(),
            inject: None,
            answered: 0,
        }
    }

    /// Answers the next request with `raw` instead of a reading.
    pub fn inject_reply(&mut self, raw: &'a [u8]) {
        self.inject = Some(raw);
    }

    /// Whether an injected reply still waits for its request.
    pub fn injection_pending(&self) -> bool {
        self.inject.is_some()
    }

    /// Requests answered so far (injected answers included).
    pub fn answered(&self) -> u32 {
        self.answered
    }

    fn answer(&mut self, seq: u32) {
        let mut reply = heapless::String::<LINE_MAX>::new();
        let bytes = match self.inject.take() {
            Some(raw) => raw,
            None => {
                let at = self.truth.get().position;
                let z = self.sensor.sample(&at, &self.target, &mut self.rng);
                if format_reply(&mut reply, seq, z).is_err() {
                    return;
                }
                reply.as_bytes()
            }
        };
        if SIM_TX - self.out.len() < bytes.len() {
            return;
        }
        for &b in bytes {
            let _ = self.out.push_back(b);
        }
        self.answered = self.answered.wrapping_add(1);
    }
}

impl<S> ErrorType for SimBearing<'_, S> {
    type Error = Infallible;
}

impl<S: Sensor> Write for SimBearing<'_, S> {
    fn write(&mut self, buf: &[u8]) -> Result<usize, Infallible> {
        for &b in buf {
            if self.line.push(b) == Feed::Line {
                if let Ok(seq) = parse_request(self.line.line()) {
                    self.answer(seq);
                }
            }
        }
        Ok(buf.len())
    }

    fn flush(&mut self) -> Result<(), Infallible> {
        Ok(())
    }
}

impl<S: Sensor> WriteReady for SimBearing<'_, S> {
    fn write_ready(&mut self) -> Result<bool, Infallible> {
        Ok(true)
    }
}

impl<S: Sensor> Read for SimBearing<'_, S> {
    fn read(&mut self, buf: &mut [u8]) -> Result<usize, Infallible> {
        let mut n = 0;
        for slot in buf.iter_mut() {
            let Some(b) = self.out.pop_front() else { break };
            *slot = b;
            n += 1;
        }
        Ok(n)
    }
}

impl<S: Sensor> ReadReady for SimBearing<'_, S> {
    fn read_ready(&mut self) -> Result<bool, Infallible> {
        Ok(!self.out.is_empty())
    }
}

/// The simulated vehicle: applies each setpoint to the true state with `dynamics`.
#[derive(Debug, Clone, Copy)]
pub struct SimPlant<'a> {
    truth: &'a Cell<Kinematics>,
    dynamics: Dynamics,
    applied: u32,
}

impl<'a> SimPlant<'a> {
    /// A plant moving `truth`.
    pub fn new(truth: &'a Cell<Kinematics>, dynamics: Dynamics) -> Self {
        Self {
            truth,
            dynamics,
            applied: 0,
        }
    }

    /// Setpoints applied so far.
    pub fn applied(&self) -> u32 {
        self.applied
    }
}

impl SetpointSink for SimPlant<'_> {
    fn apply(&mut self, _step: u32, u: [f32; 2]) -> Result<(), SetpointError> {
        if !u.iter().all(|c| c.is_finite()) {
            return Err(SetpointError::NotFinite);
        }
        let k = self.dynamics.step(&self.truth.get(), u.into());
        self.truth.set(k);
        self.applied = self.applied.wrapping_add(1);
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::bearing::{BearingError, BearingSource, SerialBearing};
    use cosearch_core::sensor::bearing;
    use cosearch_core::{BearingSensor, Domain};

    fn truth() -> Cell<Kinematics> {
        Cell::new(Kinematics {
            position: [5.0, 5.0].into(),
            velocity: [0.0, 0.0].into(),
        })
    }

    #[test]
    fn answers_requests_with_noisy_bearings_and_injected_faults() {
        let t = truth();
        let sensor = BearingSensor::bounded(0.1).unwrap();
        let mut s = SerialBearing::new(SimBearing::new(sensor, [30.0, 30.0], &t, 4));
        let psi = bearing(&t.get().position, 30.0, 30.0);
        let mut err = 0.0f32;
        for _ in 0..20 {
            let seq = s.request().unwrap();
            let r = s.poll_reading().unwrap().unwrap();
            assert_eq!(r.seq, seq);
            err = err.max((r.bearing - psi).abs());
        }
        assert!(err > 0.0 && err < 0.5, "{err}");
        s.io_mut().inject_reply(b"$BRG,99,0.1*00\r\n");
        s.request().unwrap();
        assert_eq!(s.poll_reading(), Err(BearingError::Checksum));
        assert_eq!(s.poll_reading(), Ok(None));
        assert_eq!(s.io_mut().answered(), 21);
    }

    #[test]
    fn the_plant_follows_the_dynamics() {
        let t = truth();
        let field = Domain::new([0.0, 0.0], [40.0, 40.0]).unwrap();
        let d = Dynamics::new(1.0, 1.0, 4.0, field).unwrap();
        let mut p = SimPlant::new(&t, d);
        p.apply(0, [1.0, 0.5]).unwrap();
        assert_eq!(t.get().position, nalgebra::Vector2::new(6.0, 5.5));
        assert_eq!(p.apply(1, [f32::NAN, 0.0]), Err(SetpointError::NotFinite));
        assert_eq!(p.applied(), 1);
    }
}
