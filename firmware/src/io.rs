//! Non-blocking use of embedded-io ports, shared by the drivers.
//!
//! Every driver reads only after `read_ready()` said yes and writes only after
//! `write_ready()` said yes, and never calls `flush()` (which blocks on a UART), so
//! no driver call waits for a device. Bytes come through a small [`RxChunk`] so one
//! `read` can fetch several bytes while the driver still consumes them one at a
//! time (a line or frame may end inside a chunk; the rest stays for the next call).
//!
//! Invariants: a chunk holds at most `C` bytes and hands each out exactly once, in
//! order; indices never leave the buffer (a port claiming to have read more than
//! the buffer is clamped).

use embedded_io::{ErrorKind, Read, ReadReady, Write, WriteReady};

/// The [`ErrorKind`] of a port error: drivers' errors stay `Copy` and independent
/// of the port type.
pub(crate) fn kind<E: embedded_io::Error>(e: E) -> ErrorKind {
    e.kind()
}

/// A read-ahead buffer of up to `C` bytes between a port and a byte-wise parser.
#[derive(Debug, Clone)]
pub(crate) struct RxChunk<const C: usize> {
    buf: [u8; C],
    pos: usize,
    len: usize,
}

impl<const C: usize> RxChunk<C> {
    pub(crate) const fn new() -> Self {
        Self {
            buf: [0; C],
            pos: 0,
            len: 0,
        }
    }

    /// The next byte: buffered, else read from the port if it has data; `Ok(None)`
    /// when nothing is ready (never blocks).
    pub(crate) fn next<IO: Read + ReadReady>(
        &mut self,
        io: &mut IO,
    ) -> Result<Option<u8>, ErrorKind> {
        if self.pos >= self.len {
            self.pos = 0;
            self.len = 0;
            if !io.read_ready().map_err(kind)? {
                return Ok(None);
            }
            self.len = io.read(&mut self.buf).map_err(kind)?.min(C);
        }
        let b = self.buf.get(self.pos).copied();
        if b.is_some() {
            self.pos += 1;
        }
        Ok(b)
    }
}

/// Why [`write_whole`] did not put all of `bytes` on the port.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum TxError {
    /// The port was not ready, or accepted fewer bytes than given.
    Full,
    /// The port failed.
    Io(ErrorKind),
}

/// Writes `bytes` with one `write` call if the port is ready; anything short of all
/// of them is [`TxError::Full`] (what was accepted stays accepted: the framing of
/// each protocol lets the far end resynchronize).
pub(crate) fn write_whole<IO: Write + WriteReady>(
    io: &mut IO,
    bytes: &[u8],
) -> Result<(), TxError> {
    if bytes.is_empty() {
        return Ok(());
    }
    if !io.write_ready().map_err(|e| TxError::Io(kind(e)))? {
        return Err(TxError::Full);
    }
    let n = io.write(bytes).map_err(|e| TxError::Io(kind(e)))?;
    if n < bytes.len() {
        Err(TxError::Full)
    } else {
        Ok(())
    }
}
