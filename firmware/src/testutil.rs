//! Test doubles for the drivers (host tests only).
//!
//! - [`NbSerial`] adapts a byte-wise `embedded-hal-nb` serial port, such as
//!   `embedded-hal-mock`'s serial mock, to the `embedded_io` traits the drivers use:
//!   `read_ready` fetches one byte ahead (a scripted `WouldBlock` means "nothing
//!   yet"), `read` hands out one byte, `write` writes until the port would block.
//! - [`ScriptIo`] is an in-memory port: bytes fed by the test are read, written
//!   bytes are kept in `tx`; `tx_room` limits what one write accepts (a full
//!   outgoing buffer), `fail` makes every call fail.
//!
//! Invariants: none of these panic on their own; the mock they wrap panics on
//! unexpected calls, which is what the tests check.

use embedded_hal_nb::nb;
use embedded_hal_nb::serial::{Read as NbRead, Write as NbWrite};
use embedded_io::{ErrorKind, ErrorType, Read, ReadReady, Write, WriteReady};
use std::collections::VecDeque;

/// `embedded_io` over a byte-wise non-blocking serial port.
pub struct NbSerial<S> {
    port: S,
    peeked: Option<u8>,
}

impl<S> NbSerial<S> {
    pub fn new(port: S) -> Self {
        Self { port, peeked: None }
    }
}

impl<S> ErrorType for NbSerial<S> {
    type Error = ErrorKind;
}

impl<S: NbRead<u8>> ReadReady for NbSerial<S> {
    fn read_ready(&mut self) -> Result<bool, ErrorKind> {
        if self.peeked.is_none() {
            match self.port.read() {
                Ok(b) => self.peeked = Some(b),
                Err(nb::Error::WouldBlock) => return Ok(false),
                Err(nb::Error::Other(_)) => return Err(ErrorKind::Other),
            }
        }
        Ok(true)
    }
}

impl<S: NbRead<u8>> Read for NbSerial<S> {
    fn read(&mut self, buf: &mut [u8]) -> Result<usize, ErrorKind> {
        let Some(slot) = buf.first_mut() else {
            return Ok(0);
        };
        let b = match self.peeked.take() {
            Some(b) => b,
            None => nb::block!(self.port.read()).map_err(|_| ErrorKind::Other)?,
        };
        *slot = b;
        Ok(1)
    }
}

impl<S: NbWrite<u8>> WriteReady for NbSerial<S> {
    fn write_ready(&mut self) -> Result<bool, ErrorKind> {
        Ok(true)
    }
}

impl<S: NbWrite<u8>> Write for NbSerial<S> {
    fn write(&mut self, buf: &[u8]) -> Result<usize, ErrorKind> {
        let mut n = 0;
        for &b in buf {
            match self.port.write(b) {
                Ok(()) => n += 1,
                Err(nb::Error::WouldBlock) => break,
                Err(nb::Error::Other(_)) if n == 0 => return Err(ErrorKind::Other),
                Err(nb::Error::Other(_)) => break,
            }
        }
        Ok(n)
    }

    fn flush(&mut self) -> Result<(), ErrorKind> {
        Ok(())
    }
}

/// An in-memory serial port driven by the test.
#[derive(Debug, Default)]
pub struct ScriptIo {
    rx: VecDeque<u8>,
    /// Everything written.
    pub tx: Vec<u8>,
    /// Most bytes one write accepts (`Some(0)`: not ready); `None`: unlimited.
    pub tx_room: Option<usize>,
    /// Most bytes one read returns.
    pub read_chunk: usize,
    /// Every call fails.
    pub fail: bool,
}

impl ScriptIo {
    pub fn new() -> Self {
        Self::with_read_chunk(usize::MAX)
    }

    pub fn with_read_chunk(read_chunk: usize) -> Self {
        Self {
            read_chunk,
            ..Self::default()
        }
    }

    /// Queues bytes to be read.
    pub fn feed(&mut self, bytes: &[u8]) {
        self.rx.extend(bytes);
    }

    /// Bytes not read yet.
    pub fn pending(&self) -> usize {
        self.rx.len()
    }
}

impl ErrorType for ScriptIo {
    type Error = ErrorKind;
}

impl Read for ScriptIo {
    fn read(&mut self, buf: &mut [u8]) -> Result<usize, ErrorKind> {
        if self.fail {
            return Err(ErrorKind::Other);
        }
        let n = buf.len().min(self.rx.len()).min(self.read_chunk);
        for (slot, b) in buf.iter_mut().zip(self.rx.drain(..n)) {
            *slot = b;
        }
        Ok(n)
    }
}

impl ReadReady for ScriptIo {
    fn read_ready(&mut self) -> Result<bool, ErrorKind> {
        if self.fail {
            return Err(ErrorKind::Other);
        }
        Ok(!self.rx.is_empty())
    }
}

impl Write for ScriptIo {
    fn write(&mut self, buf: &[u8]) -> Result<usize, ErrorKind> {
        if self.fail {
            return Err(ErrorKind::Other);
        }
        let n = buf.len().min(self.tx_room.unwrap_or(usize::MAX));
        self.tx.extend_from_slice(&buf[..n]);
        Ok(n)
    }

    fn flush(&mut self) -> Result<(), ErrorKind> {
        Ok(())
    }
}

impl WriteReady for ScriptIo {
    fn write_ready(&mut self) -> Result<bool, ErrorKind> {
        if self.fail {
            return Err(ErrorKind::Other);
        }
        Ok(self.tx_room != Some(0))
    }
}

/// A port wrapper whose writes can be throttled from outside while a vehicle owns
/// it: while `full` is set, the port is not ready to write.
pub struct Throttle<'a, IO> {
    pub io: IO,
    pub full: &'a std::cell::Cell<bool>,
}

impl<IO: ErrorType> ErrorType for Throttle<'_, IO> {
    type Error = IO::Error;
}

impl<IO: Read> Read for Throttle<'_, IO> {
    fn read(&mut self, buf: &mut [u8]) -> Result<usize, IO::Error> {
        self.io.read(buf)
    }
}

impl<IO: ReadReady> ReadReady for Throttle<'_, IO> {
    fn read_ready(&mut self) -> Result<bool, IO::Error> {
        self.io.read_ready()
    }
}

impl<IO: Write> Write for Throttle<'_, IO> {
    fn write(&mut self, buf: &[u8]) -> Result<usize, IO::Error> {
        if self.full.get() {
            return Ok(0);
        }
        self.io.write(buf)
    }

    fn flush(&mut self) -> Result<(), IO::Error> {
        self.io.flush()
    }
}

impl<IO: WriteReady> WriteReady for Throttle<'_, IO> {
    fn write_ready(&mut self) -> Result<bool, IO::Error> {
        Ok(!self.full.get() && self.io.write_ready()?)
    }
}
