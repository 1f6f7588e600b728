//! Simulated devices, so the real drivers and runtime run without hardware (host
//! tests, or several vehicles on one MCU under QEMU).
//!
//! - [`SimBearing`]: the far end of the bearing protocol ([`crate::bearing`]) as an
//!   `embedded_io` serial device. Each `$BRQ,<seq>` request is answered with
//!   `$BRG,<seq>,<z>` where `z` is drawn with core's sensor model
//!   ([`Sensor::sample`]) from the vehicle's true position to the target, with a
//!   seeded [`Rng`]. [`SimBearing::inject_reply`] replaces the next answer with raw
//!   bytes (fault injection).
//! - [`SimAutopilot`]: the far end of the MAVLink link ([`crate::autopilot::mav`])
//!   as an `embedded_io` serial device: a perfect autopilot, whose true state
//!   becomes each position + velocity setpoint and which answers with its
//!   position, so the next bearing is taken where the vehicle went.
//! - [`SimPlant`]: the same perfect autopilot without the link, an
//!   [`Autopilot`] in-process, with switches for navigation and heartbeat loss.
//!
//! They share the vehicle's true state through a `Cell<Kinematics>`.
//!
//! Invariants: deterministic from the seed and the request sequence; bounded
//! buffers (a request arriving while [`SIM_TX`] bytes of replies are still unread is
//! dropped, as a real sensor's would be, and so is an autopilot reply beyond
//! [`SIM_AUTOPILOT_TX`]); requests that do not parse get no answer; a
//! non-finite setpoint moves nothing.

use crate::autopilot::mav::{encode, Deframer, FRAME_MAX};
use crate::autopilot::{Autopilot, AutopilotError, FieldFrame, Fix, MavConfig, Setpoint, Status};
use crate::bearing::{format_reply, parse_request};
use crate::line::{Feed, LineBuffer, LINE_MAX};
use core::cell::Cell;
use core::convert::Infallible;
use cosearch_core::math;
use cosearch_core::vehicle::Kinematics;
use cosearch_core::{Rng, Sensor, State};
use embedded_io::{ErrorType, Read, ReadReady, Write, WriteReady};
use mavlink::dialects::common::{
    MavAutopilot, MavState, MavType, COMMAND_LONG_DATA, HEARTBEAT_DATA, LOCAL_POSITION_NED_DATA,
    SET_POSITION_TARGET_LOCAL_NED_DATA,
};
use mavlink::{MavlinkVersion, MessageData};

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
        if enqueue(&mut self.out, bytes) {
            self.answered = self.answered.wrapping_add(1);
        }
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
        Ok(dequeue(&mut self.out, buf))
    }
}

impl<S: Sensor> ReadReady for SimBearing<'_, S> {
    fn read_ready(&mut self) -> Result<bool, Infallible> {
        Ok(!self.out.is_empty())
    }
}

/// Queues `bytes` whole for the far end to read, or none of them (a full
/// device drops what does not fit); whether they went in.
fn enqueue<const N: usize>(out: &mut heapless::Deque<u8, N>, bytes: &[u8]) -> bool {
    if N - out.len() < bytes.len() {
        return false;
    }
    for &b in bytes {
        let _ = out.push_back(b);
    }
    true
}

/// Hands queued bytes to a reader: as many as fit `buf`.
fn dequeue<const N: usize>(out: &mut heapless::Deque<u8, N>, buf: &mut [u8]) -> usize {
    let mut n = 0;
    for slot in buf.iter_mut() {
        let Some(b) = out.pop_front() else { break };
        *slot = b;
        n += 1;
    }
    n
}

/// A perfect in-process autopilot (no link): the true state becomes each
/// setpoint at once, a fix of it arrives on every [`Autopilot::service`], and
/// the autopilot is always heard. Its faults are switched by hand, for tests
/// of the failsafes: [`SimPlant::silence_navigation`], [`SimPlant::silence_heartbeat`].
#[derive(Debug, Clone, Copy)]
pub struct SimPlant<'a> {
    truth: &'a Cell<Kinematics>,
    applied: u32,
    landed: bool,
    navigation: bool,
    heartbeat: bool,
    fix: Option<Fix>,
    fixes: u32,
    heard_ms: Option<u64>,
    status: Status,
}

impl<'a> SimPlant<'a> {
    /// A plant whose state is `truth`.
    pub fn new(truth: &'a Cell<Kinematics>) -> Self {
        Self {
            truth,
            applied: 0,
            landed: false,
            navigation: true,
            heartbeat: true,
            fix: None,
            fixes: 0,
            heard_ms: None,
            status: Status::Active,
        }
    }

    /// Setpoints applied so far.
    pub fn applied(&self) -> u32 {
        self.applied
    }

    /// Whether a landing was commanded.
    pub fn landed(&self) -> bool {
        self.landed
    }

    /// What the vehicle's heartbeat says.
    pub fn status(&self) -> Status {
        self.status
    }

    /// Stops (or resumes) sending fixes.
    pub fn silence_navigation(&mut self, silent: bool) {
        self.navigation = !silent;
    }

    /// Stops (or resumes) the autopilot's heartbeat.
    pub fn silence_heartbeat(&mut self, silent: bool) {
        self.heartbeat = !silent;
    }
}

impl Autopilot for SimPlant<'_> {
    fn service(&mut self, now_ms: u64) -> Result<(), AutopilotError> {
        if self.navigation {
            self.fix = Some(Fix {
                kinematics: self.truth.get(),
                received_ms: now_ms,
            });
            self.fixes = self.fixes.wrapping_add(1);
        }
        if self.heartbeat {
            self.heard_ms = Some(now_ms);
        }
        Ok(())
    }

    fn send_setpoint(&mut self, s: Setpoint, _now_ms: u64) -> Result<(), AutopilotError> {
        if !s.is_finite() {
            return Err(AutopilotError::NotFinite);
        }
        self.truth.set(Kinematics {
            position: s.position.into(),
            velocity: s.velocity.into(),
        });
        self.applied = self.applied.wrapping_add(1);
        Ok(())
    }

    fn send_land(&mut self, _now_ms: u64) -> Result<(), AutopilotError> {
        self.landed = true;
        Ok(())
    }

    fn fix(&self) -> Option<Fix> {
        self.fix
    }

    fn fixes(&self) -> u32 {
        self.fixes
    }

    fn heartbeat_ms(&self) -> Option<u64> {
        self.heard_ms
    }

    fn set_status(&mut self, status: Status) {
        self.status = status;
    }
}

/// How a simulated autopilot flies its vehicle ([`SimAutopilot`]).
pub trait Motion {
    /// Whether each setpoint is answered at once with a position.
    fn replies(&self) -> bool;
    /// The vehicle is told to be at `setpoint` (position and velocity) now.
    fn command(&mut self, truth: &Cell<Kinematics>, setpoint: Kinematics);
    /// Time passes to `now_ms`; `true` when a position report is due.
    fn advance(&mut self, truth: &Cell<Kinematics>, now_ms: u64) -> bool;
    /// What the autopilot reports of the true state `k` (its navigation error).
    fn report(&mut self, k: Kinematics) -> Kinematics;
}

/// A perfect autopilot: the vehicle is wherever it was told to be, at once,
/// and reports exactly that, in answer to each setpoint.
#[derive(Debug, Clone, Copy, Default)]
pub struct Perfect;

impl Motion for Perfect {
    fn replies(&self) -> bool {
        true
    }
    fn command(&mut self, truth: &Cell<Kinematics>, setpoint: Kinematics) {
        truth.set(setpoint);
    }
    fn advance(&mut self, _: &Cell<Kinematics>, _: u64) -> bool {
        false
    }
    fn report(&mut self, k: Kinematics) -> Kinematics {
        k
    }
}

/// A real autopilot's imperfections, for [`Tracking`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TrackingConfig {
    /// Position gain of the tracking controller, 1/s^2.
    pub kp: f32,
    /// Velocity gain, 1/s.
    pub kd: f32,
    /// Acceleration limit per axis, m/s^2.
    pub accel_max: f32,
    /// Wind gusts: an acceleration drawn uniformly in +-`gust` per axis, m/s^2.
    pub gust: f32,
    /// How long a gust lasts, ms.
    pub gust_ms: u64,
    /// Navigation error: each reported position lies uniformly within this
    /// distance of the true one, m.
    pub nav_noise_m: f32,
    /// Position report period, ms (10 Hz or more: 100 or less).
    pub publish_ms: u64,
}

/// A second-order tracking autopilot: acceleration `kp (p* - p) + kd (v* - v)`
/// towards the latest setpoint `(p*, v*)` plus the gust, clamped to
/// `accel_max`, integrated in 1 ms steps; positions reported every
/// `publish_ms` with bounded noise. Keeps the largest distance between the
/// vehicle and its latest setpoint, and between a report and the truth.
#[derive(Debug, Clone)]
pub struct Tracking {
    config: TrackingConfig,
    setpoint: Option<Kinematics>,
    rng: Rng,
    gust: [f32; 2],
    next_gust_ms: u64,
    now_ms: Option<u64>,
    next_report_ms: u64,
    worst_tracking_m: f32,
    worst_nav_m: f32,
}

impl Tracking {
    /// The model, its gusts and noise seeded from `seed`.
    pub fn new(config: TrackingConfig, seed: u64) -> Self {
        Self {
            config,
            setpoint: None,
            rng: Rng::new(seed),
            gust: [0.0; 2],
            next_gust_ms: 0,
            now_ms: None,
            next_report_ms: 0,
            worst_tracking_m: 0.0,
            worst_nav_m: 0.0,
        }
    }

    /// The largest distance between the vehicle and its latest setpoint so far, m.
    pub fn worst_tracking_m(&self) -> f32 {
        self.worst_tracking_m
    }

    /// The largest navigation error reported so far, m.
    pub fn worst_nav_m(&self) -> f32 {
        self.worst_nav_m
    }
}

impl Motion for Tracking {
    fn replies(&self) -> bool {
        false
    }
    fn command(&mut self, _: &Cell<Kinematics>, setpoint: Kinematics) {
        self.setpoint = Some(setpoint);
    }
    fn advance(&mut self, truth: &Cell<Kinematics>, now_ms: u64) -> bool {
        let c = self.config;
        let from = *self.now_ms.get_or_insert(now_ms);
        let dt = 0.001f32;
        let mut k = truth.get();
        for t in from..now_ms {
            if t >= self.next_gust_ms {
                self.next_gust_ms = t.saturating_add(c.gust_ms.max(1));
                self.gust = [0, 1].map(|_| self.rng.uniform_in(-c.gust, c.gust));
            }
            // Before its first setpoint an autopilot holds where it is.
            let target = *self.setpoint.get_or_insert(Kinematics {
                velocity: nalgebra::Vector2::zeros(),
                ..k
            });
            let mut a =
                (target.position - k.position) * c.kp + (target.velocity - k.velocity) * c.kd;
            a[0] = math::clamp(a[0] + self.gust[0], -c.accel_max, c.accel_max);
            a[1] = math::clamp(a[1] + self.gust[1], -c.accel_max, c.accel_max);
            k.velocity += a * dt;
            k.position += k.velocity * dt;
            let off = (target.position - k.position).norm();
            self.worst_tracking_m = self.worst_tracking_m.max(off);
        }
        truth.set(k);
        self.now_ms = Some(now_ms);
        if now_ms >= self.next_report_ms {
            self.next_report_ms = now_ms.saturating_add(c.publish_ms.max(1));
            return true;
        }
        false
    }
    fn report(&mut self, k: Kinematics) -> Kinematics {
        // Uniform in the disc of radius nav_noise_m.
        let r = self.config.nav_noise_m * math::sqrt(self.rng.uniform());
        let phi = core::f32::consts::TAU * self.rng.uniform();
        let noisy = k.position + nalgebra::Vector2::new(r * math::cos(phi), r * math::sin(phi));
        self.worst_nav_m = self.worst_nav_m.max((noisy - k.position).norm());
        Kinematics {
            position: noisy,
            ..k
        }
    }
}

/// Either autopilot, chosen at run time (a simulated world's configuration).
#[derive(Debug, Clone)]
pub enum AnyMotion {
    /// [`Perfect`].
    Perfect(Perfect),
    /// [`Tracking`].
    Tracking(Tracking),
}

impl Motion for AnyMotion {
    fn replies(&self) -> bool {
        match self {
            Self::Perfect(m) => m.replies(),
            Self::Tracking(m) => m.replies(),
        }
    }
    fn command(&mut self, truth: &Cell<Kinematics>, setpoint: Kinematics) {
        match self {
            Self::Perfect(m) => m.command(truth, setpoint),
            Self::Tracking(m) => m.command(truth, setpoint),
        }
    }
    fn advance(&mut self, truth: &Cell<Kinematics>, now_ms: u64) -> bool {
        match self {
            Self::Perfect(m) => m.advance(truth, now_ms),
            Self::Tracking(m) => m.advance(truth, now_ms),
        }
    }
    fn report(&mut self, k: Kinematics) -> Kinematics {
        match self {
            Self::Perfect(m) => m.report(k),
            Self::Tracking(m) => m.report(k),
        }
    }
}

/// Reply bytes a [`SimAutopilot`] buffers: a few frames.
pub const SIM_AUTOPILOT_TX: usize = 4 * FRAME_MAX;

/// The far end of a [`crate::MavAutopilot`]: a perfect autopilot speaking
/// MAVLink 2 on an in-memory serial port. Each `SET_POSITION_TARGET_LOCAL_NED`
/// sets the true state (through the [`FieldFrame`]), and is answered with a
/// `LOCAL_POSITION_NED` of it; each `HEARTBEAT` of the vehicle with the
/// autopilot's own `HEARTBEAT` and a position; a `COMMAND_LONG` landing stops
/// the vehicle where it is. Replies that do not fit [`SIM_AUTOPILOT_TX`] are
/// dropped, as a full UART's would be.
pub struct SimAutopilot<'a, M = Perfect> {
    truth: &'a Cell<Kinematics>,
    motion: M,
    frame: FieldFrame,
    system: u8,
    component: u8,
    deframer: Deframer,
    out: heapless::Deque<u8, SIM_AUTOPILOT_TX>,
    sequence: u8,
    setpoints: u32,
    landed: bool,
}

impl<'a> SimAutopilot<'a> {
    /// The perfect autopilot (system `config.system_id`, component
    /// `config.autopilot_component`) of the vehicle whose true state is `truth`.
    pub fn new(truth: &'a Cell<Kinematics>, config: &MavConfig) -> Self {
        Self::with_motion(truth, config, Perfect)
    }
}

impl<'a, M: Motion> SimAutopilot<'a, M> {
    /// The autopilot of the vehicle whose true state is `truth`, flying it
    /// with `motion`.
    pub fn with_motion(truth: &'a Cell<Kinematics>, config: &MavConfig, motion: M) -> Self {
        Self {
            truth,
            motion,
            frame: config.frame,
            system: config.system_id,
            component: config.autopilot_component,
            deframer: Deframer::new(),
            out: heapless::Deque::new(),
            sequence: 0,
            setpoints: 0,
            landed: false,
        }
    }

    /// Setpoints applied so far.
    pub fn setpoints(&self) -> u32 {
        self.setpoints
    }

    /// Whether a landing was commanded.
    pub fn landed(&self) -> bool {
        self.landed
    }

    /// The motion model.
    pub fn motion(&self) -> &M {
        &self.motion
    }

    /// Holds the vehicle where it is, at rest (a lost offboard stream).
    pub fn hold(&mut self) {
        let k = self.truth.get();
        self.motion.command(
            self.truth,
            Kinematics {
                velocity: [0.0; 2].into(),
                ..k
            },
        );
    }

    /// Lets time pass to `now_ms`: the motion model flies the vehicle and
    /// publishes its position when one is due.
    pub fn tick(&mut self, now_ms: u64) {
        if self.motion.advance(self.truth, now_ms) {
            self.position();
        }
    }

    fn reply<D: mavlink::MessageData>(&mut self, data: &D) {
        let bytes = encode(self.system, self.component, self.sequence, data);
        if enqueue(&mut self.out, &bytes) {
            self.sequence = self.sequence.wrapping_add(1);
        }
    }

    fn position(&mut self) {
        let k = self.motion.report(self.truth.get());
        let [x, y, z] = self.frame.position_to_ned([k.position[0], k.position[1]]);
        let [vx, vy, vz] = self.frame.velocity_to_ned([k.velocity[0], k.velocity[1]]);
        self.reply(&LOCAL_POSITION_NED_DATA {
            time_boot_ms: self.setpoints,
            x,
            y,
            z,
            vx,
            vy,
            vz,
        });
    }

    /// What a frame of the vehicle asks for.
    fn answer(&mut self, id: u32, payload: &[u8]) {
        match id {
            HEARTBEAT_DATA::ID => {
                self.reply(&HEARTBEAT_DATA {
                    mavtype: MavType::MAV_TYPE_QUADROTOR,
                    autopilot: MavAutopilot::MAV_AUTOPILOT_GENERIC,
                    system_status: MavState::MAV_STATE_ACTIVE,
                    mavlink_version: 3,
                    ..HEARTBEAT_DATA::DEFAULT
                });
                self.position();
            }
            SET_POSITION_TARGET_LOCAL_NED_DATA::ID => {
                let Ok(m) = SET_POSITION_TARGET_LOCAL_NED_DATA::deser(MavlinkVersion::V2, payload)
                else {
                    return;
                };
                let k = Kinematics {
                    position: self.frame.position_from_ned([m.x, m.y, m.z]).into(),
                    velocity: self.frame.velocity_from_ned([m.vx, m.vy, m.vz]).into(),
                };
                if !self.landed
                    && k.position
                        .iter()
                        .chain(k.velocity.iter())
                        .all(|v| v.is_finite())
                {
                    self.motion.command(self.truth, k);
                    self.setpoints = self.setpoints.wrapping_add(1);
                }
                if self.motion.replies() {
                    self.position();
                }
            }
            COMMAND_LONG_DATA::ID => {
                self.landed = true;
                let k = self.truth.get();
                self.motion.command(
                    self.truth,
                    Kinematics {
                        velocity: [0.0; 2].into(),
                        ..k
                    },
                );
            }
            _ => {}
        }
    }
}

/// The CRC_EXTRA of the messages an autopilot reads from the vehicle.
fn autopilot_extra(id: u32) -> Option<u8> {
    match id {
        HEARTBEAT_DATA::ID => Some(HEARTBEAT_DATA::EXTRA_CRC),
        SET_POSITION_TARGET_LOCAL_NED_DATA::ID => {
            Some(SET_POSITION_TARGET_LOCAL_NED_DATA::EXTRA_CRC)
        }
        COMMAND_LONG_DATA::ID => Some(COMMAND_LONG_DATA::EXTRA_CRC),
        _ => None,
    }
}

impl<M> ErrorType for SimAutopilot<'_, M> {
    type Error = Infallible;
}

impl<M: Motion> Write for SimAutopilot<'_, M> {
    fn write(&mut self, buf: &[u8]) -> Result<usize, Infallible> {
        for &b in buf {
            let mut got: Option<(u32, heapless::Vec<u8, 255>)> = None;
            self.deframer.push(b, autopilot_extra, |f| {
                if let Ok(p) = heapless::Vec::from_slice(f.payload) {
                    got = Some((f.id, p));
                }
            });
            if let Some((id, payload)) = got {
                self.answer(id, &payload);
            }
        }
        Ok(buf.len())
    }

    fn flush(&mut self) -> Result<(), Infallible> {
        Ok(())
    }
}

impl<M: Motion> WriteReady for SimAutopilot<'_, M> {
    fn write_ready(&mut self) -> Result<bool, Infallible> {
        Ok(true)
    }
}

impl<M: Motion> Read for SimAutopilot<'_, M> {
    fn read(&mut self, buf: &mut [u8]) -> Result<usize, Infallible> {
        Ok(dequeue(&mut self.out, buf))
    }
}

impl<M: Motion> ReadReady for SimAutopilot<'_, M> {
    fn read_ready(&mut self) -> Result<bool, Infallible> {
        Ok(!self.out.is_empty())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::bearing::{BearingError, BearingSource, SerialBearing};
    use cosearch_core::sensor::bearing;
    use cosearch_core::BearingSensor;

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
    fn the_plant_is_where_it_was_told_to_be() {
        let t = truth();
        let mut p = SimPlant::new(&t);
        p.send_setpoint(
            Setpoint {
                position: [6.0, 5.5],
                velocity: [1.0, 0.5],
            },
            0,
        )
        .unwrap();
        assert_eq!(t.get().position, nalgebra::Vector2::new(6.0, 5.5));
        assert_eq!(
            p.send_setpoint(Setpoint::hold([f32::NAN, 0.0]), 1),
            Err(AutopilotError::NotFinite)
        );
        assert_eq!(p.applied(), 1);
        p.service(7).unwrap();
        assert_eq!(p.fix().unwrap().kinematics, t.get());
        assert_eq!((p.fixes(), p.heartbeat_ms()), (1, Some(7)));
        p.silence_navigation(true);
        p.silence_heartbeat(true);
        p.service(8).unwrap();
        assert_eq!((p.fixes(), p.heartbeat_ms()), (1, Some(7)));
    }

    #[test]
    fn the_mavlink_autopilot_flies_the_setpoints_and_reports_them() {
        let t = truth();
        let config = MavConfig::new(2.0);
        let mut ap = crate::MavAutopilot::new(SimAutopilot::new(&t, &config), config);
        // The vehicle's heartbeat gets the autopilot's, and a position.
        ap.service(0).unwrap();
        ap.service(1).unwrap();
        assert_eq!(ap.heartbeat_ms(), Some(1));
        assert_eq!(ap.fix().unwrap().kinematics, t.get());
        let s = Setpoint {
            position: [7.25, 3.5],
            velocity: [-0.5, 2.0],
        };
        ap.send_setpoint(s, 2).unwrap();
        ap.service(3).unwrap();
        let k = ap.fix().unwrap().kinematics;
        assert_eq!(k, t.get());
        assert_eq!(
            (k.position[0], k.position[1], k.velocity[0], k.velocity[1]),
            (7.25, 3.5, -0.5, 2.0)
        );
        assert_eq!(ap.fixes(), 2);
        ap.send_land(4).unwrap();
        assert!(ap.io_mut().landed());
        ap.send_setpoint(Setpoint::hold([1.0, 1.0]), 5).unwrap();
        assert_eq!(
            t.get().position,
            nalgebra::Vector2::new(7.25, 3.5),
            "landed: stays"
        );
        assert_eq!(ap.stats().bad_frames, 0);
    }
}
