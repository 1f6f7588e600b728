//! Bearing-sensor driver: a small NMEA-style request/reply protocol on a serial port.
//!
//! # Wire protocol
//!
//! Sentences use the framing of [`crate::line`] (`$<body>*hh\r\n`, hh the XOR of
//! the body bytes in hex). The flight computer asks, the sensor answers:
//!
//! | direction | sentence | fields |
//! | --- | --- | --- |
//! | request, host -> sensor | `$BRQ,<seq>*hh\r\n` | `seq`: decimal u32, the request number (wraps) |
//! | reply, sensor -> host | `$BRG,<seq>,<bearing>*hh\r\n` | `seq` echoed; `bearing`: radians, decimal (`-1.570796`), counter-clockwise from +x |
//!
//! Example: `$BRQ,1*5C\r\n` is answered by `$BRG,1,0.5*4D\r\n`. The bearing must
//! be finite and in [-pi, pi], give or take [`RANGE_SLACK`] for the rounding of the
//! printed digits (a sensor printing six decimals prints pi as `3.141593`, above
//! pi); +pi (and the
//! slack beyond either end) is reported as -pi, the same direction, so a reading
//! lies in core's measurement domain [-pi, pi). A reply whose `seq` is not the
//! outstanding request's is stale and never taken as a reading.
//!
//! # Driver
//!
//! [`SerialBearing`] owns its port (any `embedded_io` Read + ReadReady + Write +
//! WriteReady, e.g. a HAL UART) and gives it back with
//! [`SerialBearing::release`]. It is non-blocking: [`BearingSource::request`]
//! writes one request line if the port is ready; [`BearingSource::poll_reading`]
//! consumes whatever bytes have arrived (at most [`POLL_BUDGET`] per call) and
//! returns a reading once a whole valid reply is in. Timeouts belong to the caller
//! (the runtime, which has the time base): it reports [`BearingError::NoReply`].
//!
//! Invariants: no allocation; the line buffer holds at most
//! [`LINE_MAX`] bytes; every malformed, corrupt, stale,
//! non-finite or out-of-range reply is a typed [`BearingError`], never a reading
//! and never a panic; after any error the next call carries on with the next line.

use crate::decimal::Shortest;
use crate::io::{write_whole, RxChunk, TxError};
use crate::line::{self, Feed, LineBuffer, LineError, LINE_MAX};
use core::f32::consts::PI;
use core::fmt;
use embedded_io::{ErrorKind, Read, ReadReady, Write, WriteReady};

/// Name field of a bearing request.
pub const REQUEST: &str = "BRQ";
/// Name field of a bearing reply.
pub const REPLY: &str = "BRG";
/// Slack beyond either end of [-pi, pi] accepted as the rounding of printed digits.
pub const RANGE_SLACK: f32 = 1e-5;
/// Most bytes [`SerialBearing::poll_reading`] consumes per call (bounded work).
pub const POLL_BUDGET: usize = 2 * LINE_MAX;

/// Why no bearing was read.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub enum BearingError {
    /// The serial port failed.
    Io(ErrorKind),
    /// The port could not take the whole request line (its buffer is full).
    TxFull,
    /// No reply before the caller's deadline.
    NoReply,
    /// A reply line longer than the line buffer.
    LineTooLong,
    /// A line that is not a `$BRG,<seq>,<bearing>*hh` sentence.
    Malformed,
    /// A sentence whose checksum does not match.
    Checksum,
    /// A reply whose bearing is NaN or infinite.
    NotFinite,
    /// A reply whose bearing is outside [-pi, pi].
    OutOfRange,
    /// A valid reply to another request than the outstanding one (or to none).
    Stale,
}

impl fmt::Display for BearingError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Self::Io(k) => write!(f, "bearing port: {k:?}"),
            Self::TxFull => f.write_str("bearing port cannot take the request"),
            Self::NoReply => f.write_str("bearing sensor did not reply in time"),
            Self::LineTooLong => f.write_str("bearing reply longer than the line buffer"),
            Self::Malformed => f.write_str("bearing reply is not a $BRG sentence"),
            Self::Checksum => f.write_str("bearing reply checksum mismatch"),
            Self::NotFinite => f.write_str("bearing reply is not finite"),
            Self::OutOfRange => f.write_str("bearing reply outside [-pi, pi]"),
            Self::Stale => f.write_str("bearing reply to another request"),
        }
    }
}

impl core::error::Error for BearingError {}

impl From<LineError> for BearingError {
    fn from(e: LineError) -> Self {
        match e {
            LineError::TooLong => Self::LineTooLong,
            LineError::Malformed => Self::Malformed,
            LineError::Checksum => Self::Checksum,
        }
    }
}

/// One bearing reading.
#[derive(Debug, Clone, Copy, PartialEq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub struct BearingReading {
    /// The request it answers.
    pub seq: u32,
    /// Bearing in radians, in [-pi, pi).
    pub bearing: f32,
}

/// A source of bearings, driven without blocking.
pub trait BearingSource {
    /// Starts a measurement; returns its request number. A reply to any earlier
    /// request is stale from now on.
    fn request(&mut self) -> Result<u32, BearingError>;
    /// The reading to the outstanding request, once it has arrived.
    fn poll_reading(&mut self) -> Result<Option<BearingReading>, BearingError>;
}

impl<B: BearingSource + ?Sized> BearingSource for &mut B {
    fn request(&mut self) -> Result<u32, BearingError> {
        (**self).request()
    }
    fn poll_reading(&mut self) -> Result<Option<BearingReading>, BearingError> {
        (**self).poll_reading()
    }
}

/// Parses a reply sentence (one line without CR LF).
pub fn parse_reply(line: &[u8]) -> Result<BearingReading, BearingError> {
    let body = line::verify(line)?;
    let [name, seq, bearing] = line::fields::<3>(body).ok_or(BearingError::Malformed)?;
    if name != REPLY {
        return Err(BearingError::Malformed);
    }
    let seq: u32 = seq.parse().map_err(|_| BearingError::Malformed)?;
    let bearing = crate::decimal::parse_f32(bearing.as_bytes()).ok_or(BearingError::Malformed)?;
    if !bearing.is_finite() {
        return Err(BearingError::NotFinite);
    }
    if !(-PI - RANGE_SLACK..=PI + RANGE_SLACK).contains(&bearing) {
        return Err(BearingError::OutOfRange);
    }
    Ok(BearingReading {
        seq,
        bearing: if (-PI..PI).contains(&bearing) {
            bearing
        } else {
            -PI
        },
    })
}

/// Parses a request sentence (one line without CR LF); returns its `seq`. For
/// sensor-side code and simulators.
pub fn parse_request(line: &[u8]) -> Result<u32, BearingError> {
    let body = line::verify(line)?;
    let [name, seq] = line::fields::<2>(body).ok_or(BearingError::Malformed)?;
    if name != REQUEST {
        return Err(BearingError::Malformed);
    }
    seq.parse().map_err(|_| BearingError::Malformed)
}

/// Writes the reply sentence for `seq` and `bearing` into `out`: the shortest
/// decimal that parses back to the same f32, so a simulated sensor loses nothing
/// on the wire (at most 48 characters: every reply fits [`LINE_MAX`]).
pub fn format_reply<const C: usize>(
    out: &mut heapless::String<C>,
    seq: u32,
    bearing: f32,
) -> Result<(), fmt::Error> {
    line::sentence(out, format_args!("{REPLY},{seq},{}", Shortest(bearing)))
}

/// Writes the request sentence for `seq` into `out`.
pub fn format_request<const C: usize>(
    out: &mut heapless::String<C>,
    seq: u32,
) -> Result<(), fmt::Error> {
    line::sentence(out, format_args!("{REQUEST},{seq}"))
}

/// The bearing-sensor driver over a serial port (see the module docs).
#[derive(Debug)]
pub struct SerialBearing<IO> {
    io: IO,
    rx: RxChunk<16>,
    line: LineBuffer<LINE_MAX>,
    next_seq: u32,
    outstanding: Option<u32>,
}

impl<IO> SerialBearing<IO> {
    /// Takes ownership of the port; the first request has `seq` 1.
    pub fn new(io: IO) -> Self {
        Self {
            io,
            rx: RxChunk::new(),
            line: LineBuffer::new(),
            next_seq: 1,
            outstanding: None,
        }
    }

    /// Gives the port back.
    pub fn release(self) -> IO {
        self.io
    }

    /// The port (e.g. to reconfigure it, or a simulator's fault injection).
    pub fn io_mut(&mut self) -> &mut IO {
        &mut self.io
    }

    /// The request awaiting its reply, if any.
    pub fn outstanding(&self) -> Option<u32> {
        self.outstanding
    }
}

impl<IO: Read + ReadReady + Write + WriteReady> BearingSource for SerialBearing<IO> {
    fn request(&mut self) -> Result<u32, BearingError> {
        let seq = self.next_seq;
        self.next_seq = self.next_seq.wrapping_add(1);
        // A failed request still retires the previous one: its late reply is stale.
        self.outstanding = None;
        let mut out = heapless::String::<LINE_MAX>::new();
        format_request(&mut out, seq).map_err(|_| BearingError::Malformed)?;
        write_whole(&mut self.io, out.as_bytes()).map_err(|e| match e {
            TxError::Full => BearingError::TxFull,
            TxError::Io(k) => BearingError::Io(k),
        })?;
        self.outstanding = Some(seq);
        Ok(seq)
    }

    fn poll_reading(&mut self) -> Result<Option<BearingReading>, BearingError> {
        for _ in 0..POLL_BUDGET {
            let Some(b) = self.rx.next(&mut self.io).map_err(BearingError::Io)? else {
                return Ok(None);
            };
            match self.line.push(b) {
                Feed::Pending => {}
                Feed::Error(e) => return Err(e.into()),
                Feed::Line => {
                    let r = parse_reply(self.line.line())?;
                    if self.outstanding != Some(r.seq) {
                        return Err(BearingError::Stale);
                    }
                    self.outstanding = None;
                    return Ok(Some(r));
                }
            }
        }
        Ok(None)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::testutil::NbSerial;
    use embedded_hal_mock::eh1::serial::{Mock, Transaction as T};
    use embedded_hal_nb::nb;

    fn would_block() -> T<u8> {
        T::read_error(nb::Error::WouldBlock)
    }

    #[test]
    fn request_bytes_are_exact_and_the_reply_parses() {
        let mut mock = Mock::new(&[
            T::write_many(b"$BRQ,1*5C\r\n"),
            would_block(),
            T::read_many(b"$BRG,1,0.5*4D\r\n"),
            T::write_many(b"$BRQ,2*5F\r\n"),
            T::read_many(b"$BRG,2,0.125*4D\r\n"),
        ]);
        let mut s = SerialBearing::new(NbSerial::new(mock.clone()));
        assert_eq!(s.request(), Ok(1));
        assert_eq!(s.poll_reading(), Ok(None), "nothing arrived yet");
        let r = s.poll_reading().unwrap().unwrap();
        assert_eq!((r.seq, r.bearing), (1, 0.5));
        assert_eq!(s.outstanding(), None);
        assert_eq!(s.request(), Ok(2));
        assert_eq!(s.poll_reading().unwrap().unwrap().bearing, 0.125);
        drop(s.release());
        mock.done();
    }

    #[test]
    fn replies_that_do_not_parse_get_typed_errors_and_the_driver_recovers() {
        let bad: [(&[u8], BearingError); 9] = [
            (b"$BRG,2,0.1*00\r\n", BearingError::Checksum),
            (b"garbage\r\n", BearingError::Malformed),
            (b"$BRG,2*49\r\n", BearingError::Malformed),
            (b"$BRG,2,0.1,9*5F\r\n", BearingError::Malformed),
            (b"$BRG,2,nan*04\r\n", BearingError::NotFinite),
            (b"$BRG,2,4.0*4F\r\n", BearingError::OutOfRange),
            (b"$BRG,7,1.0*4F\r\n", BearingError::Stale),
            (
                b"$BRG,2,0.000000000000000000000000000000000000000000000000000000000000000000000000001*00\r\n",
                BearingError::LineTooLong,
            ),
            (b"$GPGLL,5057.970,N,00146.110,E,142451,A*27\r\n", BearingError::Malformed),
        ];
        let mut script = vec![
            T::write_many(b"$BRQ,1*5C\r\n"),
            T::write_many(b"$BRQ,2*5F\r\n"),
        ];
        for (line, _) in &bad {
            script.push(T::read_many(*line));
        }
        script.push(T::read_many(b"$BRG,2,0.125*4D\r\n"));
        let mut mock = Mock::new(&script);
        let mut s = SerialBearing::new(NbSerial::new(mock.clone()));
        s.request().unwrap();
        s.request().unwrap();
        for (line, want) in &bad {
            assert_eq!(
                s.poll_reading(),
                Err(*want),
                "{}",
                String::from_utf8_lossy(line)
            );
        }
        // Still waiting for request 2, and its good reply is taken.
        let r = s.poll_reading().unwrap().unwrap();
        assert_eq!((r.seq, r.bearing), (2, 0.125));
        drop(s.release());
        mock.done();
    }

    #[test]
    fn a_full_port_is_tx_full_and_port_errors_are_io() {
        use embedded_hal_nb::serial::ErrorKind as NbKind;
        let mut mock = Mock::new(&[
            T::write_many(b"$BRQ,"),
            T::write_error(b'1', nb::Error::WouldBlock),
            T::write_error(b'$', nb::Error::Other(NbKind::Other)),
            T::read_error(nb::Error::Other(NbKind::Overrun)),
        ]);
        let mut s = SerialBearing::new(NbSerial::new(mock.clone()));
        assert_eq!(s.request(), Err(BearingError::TxFull));
        assert_eq!(s.request(), Err(BearingError::Io(ErrorKind::Other)));
        assert_eq!(s.poll_reading(), Err(BearingError::Io(ErrorKind::Other)));
        drop(s.release());
        mock.done();
    }

    #[test]
    fn every_bearing_crosses_the_wire_bit_for_bit() {
        // Every 4099th f32 of [0, pi] and its negation, and the extremes (the
        // smallest subnormal prints the longest reply).
        let pi_bits = PI.to_bits();
        let sweep = (0..pi_bits).step_by(4099).chain([1, pi_bits - 1]);
        let mut out = heapless::String::<LINE_MAX>::new();
        for z in sweep.map(f32::from_bits).flat_map(|z| [z, -z]) {
            format_reply(&mut out, u32::MAX, z).unwrap();
            let line = out.as_bytes().strip_suffix(b"\r\n").unwrap();
            let got = parse_reply(line).unwrap().bearing;
            assert_eq!(got.to_bits(), z.to_bits(), "{z:e} as {out}");
        }
    }

    #[test]
    fn pi_is_reported_as_minus_pi_and_formats_round_trip() {
        let mut out = heapless::String::<LINE_MAX>::new();
        format_reply(&mut out, 9, PI).unwrap();
        let line = out.as_bytes().strip_suffix(b"\r\n").unwrap();
        assert_eq!(parse_reply(line).unwrap().bearing, -PI);
        format_reply(&mut out, 3, -1.25).unwrap();
        assert_eq!(out.as_str(), "$BRG,3,-1.25*51\r\n");
        format_request(&mut out, 42).unwrap();
        let line = out.as_bytes().strip_suffix(b"\r\n").unwrap();
        assert_eq!(parse_request(line), Ok(42));
        assert_eq!(
            parse_request(b"$BRG,1,0.5*4D"),
            Err(BearingError::Malformed)
        );
        // Printed-digit rounding at the ends is accepted; a real overshoot is not.
        for (body, want) in [
            ("BRG,1,-3.141593", Ok(-PI)),
            ("BRG,1,3.1415927", Ok(-PI)),
            ("BRG,1,-3.1415927", Ok(-PI)),
            ("BRG,1,-3.1415925", Ok(-3.1415925)),
            ("BRG,1,3.0", Ok(3.0)),
            ("BRG,1,3.1417", Err(BearingError::OutOfRange)),
            ("BRG,1,-3.1417", Err(BearingError::OutOfRange)),
            ("BRG,1,inf", Err(BearingError::NotFinite)),
            ("BRG,1,-inf", Err(BearingError::NotFinite)),
            ("BRG,1,1e3", Err(BearingError::OutOfRange)),
            ("BRG,1,0x10", Err(BearingError::Malformed)),
            ("BRG,-1,0.5", Err(BearingError::Malformed)),
            ("BRG,1,", Err(BearingError::Malformed)),
        ] {
            let mut out = heapless::String::<LINE_MAX>::new();
            line::sentence(&mut out, format_args!("{body}")).unwrap();
            let got = parse_reply(out.as_bytes().strip_suffix(b"\r\n").unwrap());
            assert_eq!(got.map(|r| r.bearing), want, "{body}");
        }
    }
}
