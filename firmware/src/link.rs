//! Radio link: sealed frames over a byte stream, with COBS framing and a CRC.
//!
//! # Wire format
//!
//! ```text
//! 0x00 | COBS( M | CRC16-hi | CRC16-lo ) | 0x00
//! ```
//!
//! - `M` is one frame of at most [`max_sealed_len`]`(V)` bytes: a
//!   [`cosearch_core::seal`] frame (the runtime seals and opens them; the link
//!   carries bytes and checks only the CRC, which tells line noise from forgery);
//! - CRC16 is CRC-16/IBM-3740 (a.k.a. CRC-16/CCITT-FALSE: poly 0x1021, init
//!   0xFFFF, no reflection, no final XOR; check value 0x29B1 over `"123456789"`)
//!   over `M`, appended big-endian;
//! - COBS ([`cobs`] crate) removes every 0x00 from `M | CRC`, and a 0x00 both opens
//!   and closes each frame. The opening delimiter ends whatever fragment came before
//!   (a frame cut short by a full transmitter, line noise), so one damaged frame
//!   never takes the next good one down with it. Empty frames (two delimiters in a
//!   row) are skipped.
//!
//! Example (`M` = `01 02 01 02`, CRC 0x8F67): `00 07 01 02 01 02 8F 67 00`.
//!
//! # Receiving
//!
//! [`SerialLink::recv`] is streaming and non-blocking: bytes may arrive in any
//! chunking; it consumes what is there (at most `2 * BUF` bytes per call) into a
//! reassembly buffer of `BUF` bytes and returns at the first complete frame: its
//! bytes `M`, or a typed [`LinkError`] for a bad one (COBS violation, truncated,
//! bad CRC, oversize), after which the next call carries on after that frame's
//! closing 0x00.
//!
//! # Sending
//!
//! [`SerialLink::send`] writes the whole frame with one `write` if the port is
//! ready. A port that is not ready or takes fewer bytes than the frame (its
//! outgoing buffer is full) gives [`LinkError::TxFull`]: the message was not sent,
//! and the caller decides to retry; nothing is dropped silently.
//!
//! Invariants: `BUF >= `[`link_buffer_len`]`(V)` (checked at compile time for every
//! `V` used); no allocation; every input byte sequence yields frames or typed
//! errors, never a panic; a frame is returned only if its CRC passed.

use crate::io::{write_whole, RxChunk, TxError};
use core::fmt;
use cosearch_core::seal::max_sealed_len;
use crc::{Crc, CRC_16_IBM_3740};
use embedded_io::{ErrorKind, Read, ReadReady, Write, WriteReady};

/// The frame check: CRC-16/IBM-3740 (CCITT-FALSE).
pub const CRC16: Crc<u16> = Crc::<u16>::new(&CRC_16_IBM_3740);
/// Bytes of the CRC appended to each message frame.
pub const CRC_LEN: usize = 2;

/// Bytes a link needs per buffer for team capacity `v`: the COBS encoding of the
/// largest sealed frame plus its CRC, and the two delimiters.
pub const fn link_buffer_len(v: usize) -> usize {
    cobs::max_encoding_length(max_sealed_len(v) + CRC_LEN) + 2
}

/// Default buffer size of a [`SerialLink`]: enough for teams of up to 8.
pub const DEFAULT_LINK_BUFFER: usize = link_buffer_len(8);

/// Why a frame was not sent or not received.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub enum LinkError {
    /// The port failed.
    Io(ErrorKind),
    /// The port's outgoing buffer cannot take the whole frame; not sent.
    TxFull,
    /// The frame is longer than the link's buffer can carry; not sent.
    TooLong,
    /// More bytes than the reassembly buffer before a delimiter; skipped to it.
    Oversize,
    /// The bytes between two delimiters are not valid COBS (garbage or a cut frame).
    Cobs,
    /// Too short to hold a message and its CRC.
    Truncated,
    /// The CRC does not match.
    Crc,
}

impl fmt::Display for LinkError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Self::Io(k) => write!(f, "link port: {k:?}"),
            Self::TxFull => f.write_str("link outgoing buffer full; frame not sent"),
            Self::TooLong => f.write_str("frame longer than the link buffer; not sent"),
            Self::Oversize => f.write_str("frame longer than the reassembly buffer"),
            Self::Cobs => f.write_str("frame is not valid COBS"),
            Self::Truncated => f.write_str("frame too short for a message and CRC"),
            Self::Crc => f.write_str("frame CRC mismatch"),
        }
    }
}

impl core::error::Error for LinkError {}

/// A frame link, driven without blocking.
pub trait Link {
    /// Sends one frame, or says why not (nothing is dropped silently).
    fn send(&mut self, frame: &[u8]) -> Result<(), LinkError>;
    /// The next received frame, `Ok(None)` if no complete one is in yet, or the
    /// error of one bad frame (the next call continues after it).
    fn recv(&mut self) -> Result<Option<&[u8]>, LinkError>;
}

impl<L: Link + ?Sized> Link for &mut L {
    fn send(&mut self, frame: &[u8]) -> Result<(), LinkError> {
        (**self).send(frame)
    }
    fn recv(&mut self) -> Result<Option<&[u8]>, LinkError> {
        (**self).recv()
    }
}

/// Encodes `frame` as one wire frame (both delimiters included) into `out`;
/// returns its length. `Err(TooLong)` if it does not fit `BUF` bytes of
/// reassembly or `out` ([`link_buffer_len`]`(V)` always suffices for a team of V).
pub fn encode_frame<const BUF: usize>(frame: &[u8], out: &mut [u8]) -> Result<usize, LinkError> {
    let long = LinkError::TooLong;
    let mut raw = [0u8; BUF];
    let m = frame.len();
    raw.get_mut(..m).ok_or(long)?.copy_from_slice(frame);
    let crc = CRC16.checksum(frame);
    raw.get_mut(m..m + CRC_LEN)
        .ok_or(long)?
        .copy_from_slice(&crc.to_be_bytes());
    let src = raw.get(..m + CRC_LEN).ok_or(long)?;
    if cobs::max_encoding_length(src.len()) + 2 > BUF {
        return Err(long);
    }
    let (open, rest) = out.split_first_mut().ok_or(long)?;
    *open = 0;
    let inner = rest.len().checked_sub(1).ok_or(long)?;
    let n = cobs::try_encode(src, rest.get_mut(..inner).ok_or(long)?).map_err(|_| long)?;
    *rest.get_mut(n).ok_or(long)? = 0;
    Ok(n + 2)
}

/// Streaming frame reassembly with resynchronization at each 0x00.
#[derive(Debug, Clone)]
pub struct Deframer<const BUF: usize> {
    buf: heapless::Vec<u8, BUF>,
    overflow: bool,
    /// Length of the frame handed out by the last [`Deframer::push`], cleared on the next.
    done: Option<usize>,
}

impl<const BUF: usize> Default for Deframer<BUF> {
    fn default() -> Self {
        Self::new()
    }
}

impl<const BUF: usize> Deframer<BUF> {
    /// Empty.
    pub const fn new() -> Self {
        Self {
            buf: heapless::Vec::new(),
            overflow: false,
            done: None,
        }
    }

    /// Feeds one byte. At a closing 0x00 returns the checked message frame `M`
    /// (CRC verified and removed), or the error of the bad frame.
    pub fn push(&mut self, b: u8) -> Option<Result<&[u8], LinkError>> {
        if self.done.take().is_some() {
            self.buf.clear();
        }
        if b != 0 {
            if !self.overflow && self.buf.push(b).is_err() {
                self.overflow = true;
                self.buf.clear();
            }
            return None;
        }
        if core::mem::take(&mut self.overflow) {
            self.buf.clear();
            return Some(Err(LinkError::Oversize));
        }
        if self.buf.is_empty() {
            return None;
        }
        let checked = Self::check(&mut self.buf);
        match checked {
            Ok(m) => {
                self.done = Some(m);
                Some(Ok(self.buf.get(..m).unwrap_or(&[])))
            }
            Err(e) => {
                self.buf.clear();
                Some(Err(e))
            }
        }
    }

    /// Decodes COBS in place and checks the CRC; returns the length of `M`.
    fn check(buf: &mut [u8]) -> Result<usize, LinkError> {
        let n = cobs::decode_in_place(buf).map_err(|_| LinkError::Cobs)?;
        let decoded = buf.get(..n).ok_or(LinkError::Cobs)?;
        let m = n
            .checked_sub(CRC_LEN)
            .filter(|&m| m > 0)
            .ok_or(LinkError::Truncated)?;
        let (body, tail) = decoded.split_at_checked(m).ok_or(LinkError::Truncated)?;
        let [hi, lo] = tail else {
            return Err(LinkError::Truncated);
        };
        if CRC16.checksum(body) != u16::from_be_bytes([*hi, *lo]) {
            return Err(LinkError::Crc);
        }
        Ok(m)
    }

    /// The frame the last [`Deframer::push`] handed out (empty if none).
    pub fn frame(&self) -> &[u8] {
        match self.done {
            Some(m) => self.buf.get(..m).unwrap_or(&[]),
            None => &[],
        }
    }

    /// Drops a partial frame.
    pub fn clear(&mut self) {
        self.buf.clear();
        self.overflow = false;
        self.done = None;
    }
}

/// The message link over a serial-like port (a radio modem's UART, or a
/// [`crate::bus::BusPort`]); `BUF` bytes per buffer (see [`link_buffer_len`]).
#[derive(Debug)]
pub struct SerialLink<IO, const BUF: usize = DEFAULT_LINK_BUFFER> {
    io: IO,
    rx: RxChunk<32>,
    deframer: Deframer<BUF>,
}

impl<IO, const BUF: usize> SerialLink<IO, BUF> {
    /// Takes ownership of the port.
    pub fn new(io: IO) -> Self {
        Self {
            io,
            rx: RxChunk::new(),
            deframer: Deframer::new(),
        }
    }

    /// Gives the port back (a partial incoming frame is dropped).
    pub fn release(self) -> IO {
        self.io
    }

    /// The port.
    pub fn io_mut(&mut self) -> &mut IO {
        &mut self.io
    }

    /// The port, shared.
    pub fn io(&self) -> &IO {
        &self.io
    }
}

impl<IO: Read + ReadReady + Write + WriteReady, const BUF: usize> Link for SerialLink<IO, BUF> {
    fn send(&mut self, frame: &[u8]) -> Result<(), LinkError> {
        let mut wire = [0u8; BUF];
        let n = encode_frame::<BUF>(frame, &mut wire)?;
        let bytes = wire.get(..n).ok_or(LinkError::TooLong)?;
        write_whole(&mut self.io, bytes).map_err(|e| match e {
            TxError::Full => LinkError::TxFull,
            TxError::Io(k) => LinkError::Io(k),
        })
    }

    fn recv(&mut self) -> Result<Option<&[u8]>, LinkError> {
        let mut closed = None;
        for _ in 0..2 * BUF {
            let Some(b) = self.rx.next(&mut self.io).map_err(LinkError::Io)? else {
                break;
            };
            match self.deframer.push(b) {
                None => {}
                Some(Err(e)) => return Err(e),
                Some(Ok(frame)) => {
                    closed = Some(frame.len());
                    break;
                }
            }
        }
        // The deframer holds the frame until its next push.
        Ok(closed.and_then(|n| self.deframer.frame().get(..n)))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::testutil::ScriptIo;
    use cosearch_core::msg::{Heartbeat, Measurement, Message};

    type L = SerialLink<ScriptIo, { link_buffer_len(4) }>;

    /// The link carries any bytes; message frames make realistic ones, with
    /// the version byte pinned at 3, the one the references below were
    /// computed for.
    fn bytes(m: Message<4>) -> Vec<u8> {
        let mut b = m.encode(&mut [0u8; 128]).unwrap().to_vec();
        b[0] = 3;
        b
    }

    fn heartbeat(vehicle: u8, step: u32) -> Vec<u8> {
        bytes(Message::Heartbeat(Heartbeat { vehicle, step }))
    }

    fn measurement() -> Vec<u8> {
        bytes(Message::Measurement(Measurement {
            vehicle: 0,
            step: 0,
            position: [5.0, 5.0],
            velocity: [0.0, 0.0],
            z: 0.5,
        }))
    }

    /// Reference bytes computed outside this crate (CRC-16/IBM-3740 and COBS by hand).
    const HEARTBEAT_1_2: &[u8] = &[0x00, 0x07, 0x03, 0x02, 0x01, 0x02, 0x62, 0x0f, 0x00];
    const MEASUREMENT: &[u8] = &[
        0x00, 0x02, 0x03, 0x01, 0x01, 0x01, 0x01, 0x03, 0xa0, 0x40, 0x01, 0x03, 0xa0, 0x40, 0x01,
        0x01, 0x01, 0x01, 0x01, 0x01, 0x01, 0x01, 0x01, 0x01, 0x04, 0x3f, 0x8b, 0x96, 0x00,
    ];

    fn frame(m: &[u8]) -> Vec<u8> {
        let mut l = L::new(ScriptIo::new());
        l.send(m).unwrap();
        l.release().tx
    }

    fn drain(l: &mut L) -> Vec<Result<Vec<u8>, LinkError>> {
        let mut out = Vec::new();
        let mut idle = 0;
        loop {
            let got = l.recv().map(|f| f.map(<[u8]>::to_vec));
            match got {
                // A call has a byte budget, and the link's read chunk may still
                // hold bytes the port no longer does: the end is two empty calls
                // with the port drained.
                Ok(None) if l.io().pending() == 0 => {
                    idle += 1;
                    if idle == 2 {
                        return out;
                    }
                }
                Ok(None) => {}
                Ok(Some(m)) => out.push(Ok(m)),
                Err(e) => out.push(Err(e)),
            }
        }
    }

    #[test]
    fn frames_are_byte_exact() {
        assert_eq!(CRC16.checksum(b"123456789"), 0x29B1);
        assert_eq!(frame(&heartbeat(1, 2)), HEARTBEAT_1_2);
        assert_eq!(frame(&measurement()), MEASUREMENT);
    }

    #[test]
    fn any_chunking_reassembles() {
        let mut stream = frame(&measurement());
        stream.extend_from_slice(HEARTBEAT_1_2);
        for cut in 0..=stream.len() {
            let mut l = L::new(ScriptIo::new());
            l.io_mut().feed(&stream[..cut]);
            let mut got = drain(&mut l);
            l.io_mut().feed(&stream[cut..]);
            got.extend(drain(&mut l));
            assert_eq!(
                got,
                vec![Ok(measurement()), Ok(heartbeat(1, 2))],
                "cut {cut}"
            );
        }
        // One byte per read.
        let mut l = L::new(ScriptIo::with_read_chunk(1));
        l.io_mut().feed(&stream);
        assert_eq!(drain(&mut l), vec![Ok(measurement()), Ok(heartbeat(1, 2))]);
    }

    #[test]
    fn garbage_truncated_corrupt_and_oversize_frames_get_typed_errors_then_resync() {
        let good = HEARTBEAT_1_2;
        let mut corrupt = good.to_vec();
        corrupt[3] ^= 0x10;
        let cut = &MEASUREMENT[..12];
        let oversize = [0x55u8; 300];
        let cases: [(&[u8], LinkError); 5] = [
            (b"\x05hello world\x00", LinkError::Cobs),
            (cut, LinkError::Cobs),
            (&corrupt, LinkError::Crc),
            (&[0x00, 0x02, 0x05, 0x00], LinkError::Truncated),
            (&oversize, LinkError::Oversize),
        ];
        for (bad, want) in cases {
            let mut l = L::new(ScriptIo::new());
            l.io_mut().feed(bad);
            if want == LinkError::Oversize {
                l.io_mut().feed(&[0x00]);
            }
            l.io_mut().feed(good);
            assert_eq!(
                drain(&mut l),
                vec![Err(want), Ok(heartbeat(1, 2))],
                "{want:?}"
            );
        }
        // A cut frame directly followed by a good one: the opening delimiter saves it.
        let mut l = L::new(ScriptIo::new());
        l.io_mut().feed(&MEASUREMENT[..20]);
        l.io_mut().feed(good);
        let got = drain(&mut l);
        assert_eq!(got.len(), 2);
        assert!(got[0].is_err());
        assert_eq!(got[1], Ok(heartbeat(1, 2)));
    }

    #[test]
    fn a_full_outgoing_buffer_is_tx_full_and_the_receiver_resyncs() {
        let mut tx = L::new(ScriptIo::new());
        tx.io_mut().tx_room = Some(5);
        assert_eq!(tx.send(&measurement()), Err(LinkError::TxFull));
        tx.io_mut().tx_room = Some(0);
        assert_eq!(tx.send(&measurement()), Err(LinkError::TxFull), "not ready");
        tx.io_mut().tx_room = None;
        tx.send(&heartbeat(1, 2)).unwrap();
        let wire = tx.release().tx;
        assert_eq!(
            wire.len(),
            5 + HEARTBEAT_1_2.len(),
            "the fragment, then the frame"
        );
        let mut rx = L::new(ScriptIo::new());
        rx.io_mut().feed(&wire);
        let got = drain(&mut rx);
        assert_eq!(got.last(), Some(&Ok(heartbeat(1, 2))));
        assert!(got[..got.len() - 1].iter().all(|r| r.is_err()));
    }

    #[test]
    fn port_errors_are_io() {
        let mut l = L::new(ScriptIo::new());
        l.io_mut().fail = true;
        assert_eq!(
            l.send(&heartbeat(1, 2)),
            Err(LinkError::Io(ErrorKind::Other))
        );
        assert_eq!(l.recv(), Err(LinkError::Io(ErrorKind::Other)));
    }

    #[test]
    fn encode_frame_reports_a_small_buffer() {
        let mut out = [0u8; 8];
        assert_eq!(
            encode_frame::<{ link_buffer_len(4) }>(&measurement(), &mut out),
            Err(LinkError::TooLong)
        );
        assert_eq!(
            encode_frame::<{ link_buffer_len(4) }>(&heartbeat(1, 2), &mut []),
            Err(LinkError::TooLong)
        );
    }
}
