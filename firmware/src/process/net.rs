//! The vehicle process's devices on a Linux host: a TCP stream as an
//! embedded-io serial port, the radio as UDP datagrams, the autopilot's MAVLink
//! datagrams as a byte stream ([`UdpPort`]), and the monotonic clock.
//!
//! Invariants: nothing blocks (every socket is non-blocking; a port that is not
//! ready says so); a datagram is one sealed frame, sent whole to every peer or
//! reported as [`LinkError::TxFull`]; a closed stream is remembered
//! ([`TcpPort::closed`]) and reads as an error, never as data.

use crate::link::{Link, LinkError};
use crate::time::TimeBase;
use embedded_io::{ErrorKind, ErrorType, Read, ReadReady, Write, WriteReady};
use std::io::{self, Read as _, Write as _};
use std::net::{SocketAddr, TcpStream, UdpSocket};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::time::Instant;

/// Largest datagram taken (a sealed frame of a team of 8 is far smaller).
const DATAGRAM_MAX: usize = 2048;

fn kind(e: &io::Error) -> ErrorKind {
    match e.kind() {
        io::ErrorKind::ConnectionReset | io::ErrorKind::BrokenPipe => ErrorKind::ConnectionReset,
        io::ErrorKind::TimedOut => ErrorKind::TimedOut,
        _ => ErrorKind::Other,
    }
}

/// One handle on a TCP stream as a serial port. Handles made by
/// [`TcpPort::handle`] share the stream, in write order, and its closed flag.
#[derive(Debug)]
pub struct TcpPort {
    stream: TcpStream,
    closed: Arc<AtomicBool>,
}

/// A stream error of a [`TcpPort`].
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct PortError(pub ErrorKind);

impl embedded_io::Error for PortError {
    fn kind(&self) -> ErrorKind {
        self.0
    }
}

impl TcpPort {
    /// The port over `stream`, made non-blocking.
    pub fn new(stream: TcpStream) -> io::Result<Self> {
        stream.set_nonblocking(true)?;
        stream.set_nodelay(true)?;
        Ok(Self {
            stream,
            closed: Arc::new(AtomicBool::new(false)),
        })
    }

    /// Another handle on the same stream (a second driver on the same link).
    pub fn handle(&self) -> io::Result<Self> {
        Ok(Self {
            stream: self.stream.try_clone()?,
            closed: self.closed.clone(),
        })
    }

    /// Whether the far end closed the stream or it failed.
    pub fn closed(&self) -> bool {
        self.closed.load(Ordering::Relaxed)
    }

    fn fail(&self, e: &io::Error) -> PortError {
        self.closed.store(true, Ordering::Relaxed);
        PortError(kind(e))
    }
}

impl ErrorType for TcpPort {
    type Error = PortError;
}

impl ReadReady for TcpPort {
    fn read_ready(&mut self) -> Result<bool, PortError> {
        let mut probe = [0u8; 1];
        match self.stream.peek(&mut probe) {
            Ok(0) => Err(self.fail(&io::ErrorKind::ConnectionReset.into())),
            Ok(_) => Ok(true),
            Err(e) if e.kind() == io::ErrorKind::WouldBlock => Ok(false),
            Err(e) => Err(self.fail(&e)),
        }
    }
}

impl Read for TcpPort {
    fn read(&mut self, buf: &mut [u8]) -> Result<usize, PortError> {
        match self.stream.read(buf) {
            Ok(0) if !buf.is_empty() => Err(self.fail(&io::ErrorKind::ConnectionReset.into())),
            Ok(n) => Ok(n),
            Err(e) if e.kind() == io::ErrorKind::WouldBlock => Ok(0),
            Err(e) => Err(self.fail(&e)),
        }
    }
}

impl WriteReady for TcpPort {
    fn write_ready(&mut self) -> Result<bool, PortError> {
        Ok(!self.closed())
    }
}

impl Write for TcpPort {
    fn write(&mut self, buf: &[u8]) -> Result<usize, PortError> {
        match self.stream.write(buf) {
            Ok(n) => Ok(n),
            Err(e) if e.kind() == io::ErrorKind::WouldBlock => Ok(0),
            Err(e) => Err(self.fail(&e)),
        }
    }

    fn flush(&mut self) -> Result<(), PortError> {
        Ok(())
    }
}

/// A UDP socket as an embedded-io byte stream: each write is one datagram to
/// the peer (MAVLink sends one frame per write); datagrams received, from
/// anyone, are read as bytes in arrival order (the MAVLink layer checks who
/// sent each frame).
#[derive(Debug)]
pub struct UdpPort {
    socket: UdpSocket,
    peer: SocketAddr,
    rx: std::collections::VecDeque<u8>,
}

impl UdpPort {
    /// Binds `bind` (non-blocking), to talk to `peer`.
    pub fn bind(bind: SocketAddr, peer: SocketAddr) -> io::Result<Self> {
        let socket = UdpSocket::bind(bind)?;
        socket.set_nonblocking(true)?;
        Ok(Self {
            socket,
            peer,
            rx: std::collections::VecDeque::new(),
        })
    }

    /// The bound address.
    pub fn local_addr(&self) -> io::Result<SocketAddr> {
        self.socket.local_addr()
    }

    /// Takes the datagrams waiting, up to a few frames' worth of bytes.
    fn fill(&mut self) -> Result<(), PortError> {
        let mut buf = [0u8; DATAGRAM_MAX];
        while self.rx.len() < 4 * DATAGRAM_MAX {
            match self.socket.recv_from(&mut buf) {
                Ok((n, _)) => self.rx.extend(&buf[..n.min(DATAGRAM_MAX)]),
                Err(e) if e.kind() == io::ErrorKind::WouldBlock => break,
                // A peer not listening yet (ICMP unreachable): no data.
                Err(e) if e.kind() == io::ErrorKind::ConnectionRefused => break,
                Err(e) => return Err(PortError(kind(&e))),
            }
        }
        Ok(())
    }
}

impl ErrorType for UdpPort {
    type Error = PortError;
}

impl ReadReady for UdpPort {
    fn read_ready(&mut self) -> Result<bool, PortError> {
        self.fill()?;
        Ok(!self.rx.is_empty())
    }
}

impl Read for UdpPort {
    fn read(&mut self, buf: &mut [u8]) -> Result<usize, PortError> {
        if self.rx.is_empty() {
            self.fill()?;
        }
        let n = buf.len().min(self.rx.len());
        for (slot, b) in buf.iter_mut().zip(self.rx.drain(..n)) {
            *slot = b;
        }
        Ok(n)
    }
}

impl WriteReady for UdpPort {
    fn write_ready(&mut self) -> Result<bool, PortError> {
        Ok(true)
    }
}

impl Write for UdpPort {
    fn write(&mut self, buf: &[u8]) -> Result<usize, PortError> {
        match self.socket.send_to(buf, self.peer) {
            Ok(n) => Ok(n),
            // A full socket buffer or a peer not up yet: nothing sent.
            Err(e)
                if matches!(
                    e.kind(),
                    io::ErrorKind::WouldBlock | io::ErrorKind::ConnectionRefused
                ) =>
            {
                Ok(0)
            }
            Err(e) => Err(PortError(kind(&e))),
        }
    }

    fn flush(&mut self) -> Result<(), PortError> {
        Ok(())
    }
}

/// The radio as UDP: each frame one datagram to every peer, every datagram
/// received one frame.
#[derive(Debug)]
pub struct UdpLink {
    socket: UdpSocket,
    peers: Vec<SocketAddr>,
    buf: Box<[u8; DATAGRAM_MAX]>,
}

impl UdpLink {
    /// Binds `bind` (non-blocking) and sends to `peers`.
    pub fn bind(bind: SocketAddr, peers: Vec<SocketAddr>) -> io::Result<Self> {
        let socket = UdpSocket::bind(bind)?;
        socket.set_nonblocking(true)?;
        Ok(Self {
            socket,
            peers,
            buf: Box::new([0; DATAGRAM_MAX]),
        })
    }

    /// The bound address.
    pub fn local_addr(&self) -> io::Result<SocketAddr> {
        self.socket.local_addr()
    }
}

impl Link for UdpLink {
    fn send(&mut self, frame: &[u8]) -> Result<(), LinkError> {
        let mut full = false;
        for peer in &self.peers {
            match self.socket.send_to(frame, peer) {
                Ok(n) if n == frame.len() => {}
                Ok(_) => full = true,
                Err(e) if e.kind() == io::ErrorKind::WouldBlock => full = true,
                // A peer that is down (ICMP unreachable) is the radio losing the
                // frame, not this vehicle's failure.
                Err(e) if e.kind() == io::ErrorKind::ConnectionRefused => {}
                Err(e) => return Err(LinkError::Io(kind(&e))),
            }
        }
        if full {
            Err(LinkError::TxFull)
        } else {
            Ok(())
        }
    }

    fn recv(&mut self) -> Result<Option<&[u8]>, LinkError> {
        loop {
            match self.socket.recv_from(&mut self.buf[..]) {
                Ok((n, _)) => return Ok(Some(&self.buf[..n.min(DATAGRAM_MAX)])),
                Err(e) if e.kind() == io::ErrorKind::WouldBlock => return Ok(None),
                Err(e) if e.kind() == io::ErrorKind::ConnectionRefused => continue,
                Err(e) => return Err(LinkError::Io(kind(&e))),
            }
        }
    }
}

/// Milliseconds of the monotonic clock since the process started its mission.
#[derive(Debug, Clone, Copy)]
pub struct WallClock {
    start: Instant,
}

impl WallClock {
    /// A clock at 0 now.
    pub fn start() -> Self {
        Self {
            start: Instant::now(),
        }
    }
}

impl TimeBase for WallClock {
    fn now_ms(&mut self) -> u64 {
        u64::try_from(self.start.elapsed().as_millis()).unwrap_or(u64::MAX)
    }
}
