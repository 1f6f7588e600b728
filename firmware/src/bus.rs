//! In-memory broadcast medium, so one MCU (or a host test) can run several vehicles
//! talking to each other through the real link framing.
//!
//! A [`Bus`] has `P` ports, each with a receive queue of `CAP` bytes (heapless,
//! no allocation). A port is an `embedded_io` serial port: what one port writes is
//! queued to every *other* port, never echoed to itself. Wrap a port in a
//! [`SerialLink`](crate::link::SerialLink) to carry core's messages.
//!
//! Delivery works like a radio: each `write` (the link writes one whole frame per
//! call) is delivered whole to every other port whose queue has room for all of
//! it, and dropped whole at every port whose queue is full, which counts an
//! overrun there ([`BusPort::overruns`]). The sender is never blocked or refused, so
//! a vehicle that stops reading loses frames itself without stalling the team.
//! Reading an empty port returns `Ok(0)` rather than blocking; the drivers only
//! read after `read_ready()`.
//!
//! The bus is single-threaded (a `RefCell` inside): keep it on the stack of `main`
//! (which never returns on an MCU) and poll the vehicles from one loop. Borrow
//! conflicts cannot arise from this crate's calls; were one to happen, the port
//! returns an error instead of panicking.
//!
//! Invariants: each queue holds at most `CAP` bytes; bytes from one writer arrive
//! in order; each port id is handed out at most once.

use core::cell::{Cell, RefCell};
use embedded_io::{ErrorKind, ErrorType, Read, ReadReady, Write, WriteReady};

/// The error of a bus port: only a re-entrant borrow, which this crate never causes.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub struct BusBusy;

impl embedded_io::Error for BusBusy {
    fn kind(&self) -> ErrorKind {
        ErrorKind::Other
    }
}

impl core::fmt::Display for BusBusy {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        f.write_str("bus already borrowed")
    }
}

impl core::error::Error for BusBusy {}

struct Queues<const P: usize, const CAP: usize> {
    rx: [heapless::Deque<u8, CAP>; P],
    overruns: [u32; P],
}

/// A broadcast medium of `P` ports with `CAP`-byte receive queues.
pub struct Bus<const P: usize, const CAP: usize> {
    queues: RefCell<Queues<P, CAP>>,
    taken: Cell<[bool; P]>,
}

impl<const P: usize, const CAP: usize> Default for Bus<P, CAP> {
    fn default() -> Self {
        Self::new()
    }
}

impl<const P: usize, const CAP: usize> Bus<P, CAP> {
    /// An empty bus.
    pub const fn new() -> Self {
        Self {
            queues: RefCell::new(Queues {
                rx: [const { heapless::Deque::new() }; P],
                overruns: [0; P],
            }),
            taken: Cell::new([false; P]),
        }
    }

    /// Port `id` (`None` if out of range or already handed out).
    pub fn port(&self, id: usize) -> Option<BusPort<'_, P, CAP>> {
        let mut taken = self.taken.get();
        let slot = taken.get_mut(id)?;
        if *slot {
            return None;
        }
        *slot = true;
        self.taken.set(taken);
        Some(BusPort { bus: self, id })
    }
}

/// One port of a [`Bus`]: an `embedded_io` serial port.
pub struct BusPort<'a, const P: usize, const CAP: usize> {
    bus: &'a Bus<P, CAP>,
    id: usize,
}

impl<const P: usize, const CAP: usize> core::fmt::Debug for BusPort<'_, P, CAP> {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        f.debug_struct("BusPort").field("id", &self.id).finish()
    }
}

impl<const P: usize, const CAP: usize> BusPort<'_, P, CAP> {
    /// The port's id.
    pub fn id(&self) -> usize {
        self.id
    }

    /// Writes this port dropped for lack of room in its queue.
    pub fn overruns(&self) -> u32 {
        self.bus
            .queues
            .try_borrow()
            .ok()
            .and_then(|q| q.overruns.get(self.id).copied())
            .unwrap_or(0)
    }

    /// Bytes waiting in this port's queue.
    pub fn pending(&self) -> usize {
        self.bus
            .queues
            .try_borrow()
            .ok()
            .and_then(|q| q.rx.get(self.id).map(|d| d.len()))
            .unwrap_or(0)
    }
}

impl<const P: usize, const CAP: usize> ErrorType for BusPort<'_, P, CAP> {
    type Error = BusBusy;
}

impl<const P: usize, const CAP: usize> Write for BusPort<'_, P, CAP> {
    fn write(&mut self, buf: &[u8]) -> Result<usize, BusBusy> {
        let mut q = self.bus.queues.try_borrow_mut().map_err(|_| BusBusy)?;
        let Queues { rx, overruns } = &mut *q;
        for (to, (queue, over)) in rx.iter_mut().zip(overruns.iter_mut()).enumerate() {
            if to == self.id || buf.is_empty() {
                continue;
            }
            if CAP - queue.len() < buf.len() {
                *over = over.saturating_add(1);
                continue;
            }
            for &b in buf {
                // Cannot fail: the room was checked above.
                let _ = queue.push_back(b);
            }
        }
        Ok(buf.len())
    }

    fn flush(&mut self) -> Result<(), BusBusy> {
        Ok(())
    }
}

impl<const P: usize, const CAP: usize> WriteReady for BusPort<'_, P, CAP> {
    fn write_ready(&mut self) -> Result<bool, BusBusy> {
        Ok(true)
    }
}

impl<const P: usize, const CAP: usize> Read for BusPort<'_, P, CAP> {
    fn read(&mut self, buf: &mut [u8]) -> Result<usize, BusBusy> {
        let mut q = self.bus.queues.try_borrow_mut().map_err(|_| BusBusy)?;
        let Some(queue) = q.rx.get_mut(self.id) else {
            return Ok(0);
        };
        let mut n = 0;
        for slot in buf.iter_mut() {
            let Some(b) = queue.pop_front() else { break };
            *slot = b;
            n += 1;
        }
        Ok(n)
    }
}

impl<const P: usize, const CAP: usize> ReadReady for BusPort<'_, P, CAP> {
    fn read_ready(&mut self) -> Result<bool, BusBusy> {
        Ok(self.pending() > 0)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::link::{Link, SerialLink};
    use cosearch_core::msg::{Heartbeat, Message};

    fn read_all<const P: usize, const CAP: usize>(p: &mut BusPort<'_, P, CAP>) -> Vec<u8> {
        let mut out = vec![0u8; 64];
        let n = p.read(&mut out).unwrap();
        out.truncate(n);
        out
    }

    #[test]
    fn every_write_reaches_every_other_port_but_not_the_sender() {
        let bus = Bus::<3, 8>::new();
        let mut a = bus.port(0).unwrap();
        let mut b = bus.port(1).unwrap();
        let mut c = bus.port(2).unwrap();
        assert!(bus.port(1).is_none() && bus.port(3).is_none());
        assert_eq!(a.write(b"hi").unwrap(), 2);
        assert_eq!(b.write(b"yo").unwrap(), 2);
        assert!(a.read_ready().unwrap());
        assert_eq!(a.pending(), 2);
        assert_eq!(read_all(&mut a), b"yo");
        assert_eq!(read_all(&mut b), b"hi");
        assert_eq!(read_all(&mut c), b"hiyo");
        assert_eq!(
            a.read(&mut [0u8; 4]).unwrap(),
            0,
            "empty port reads 0, no block"
        );
        assert!(!c.read_ready().unwrap());
    }

    #[test]
    fn a_full_receiver_loses_whole_writes_without_stalling_the_others() {
        let bus = Bus::<3, 8>::new();
        let mut a = bus.port(0).unwrap();
        let mut b = bus.port(1).unwrap();
        let c = bus.port(2).unwrap();
        a.write(b"123456").unwrap();
        read_all(&mut b);
        // c never reads: the next write fits b, not c.
        assert_eq!(a.write(b"abcd").unwrap(), 4);
        assert_eq!(read_all(&mut b), b"abcd");
        assert_eq!((b.overruns(), c.overruns()), (0, 1));
        assert_eq!(c.pending(), 6);
    }

    #[test]
    fn links_over_the_bus_carry_frames() {
        let bus = Bus::<2, 64>::new();
        let mut a = SerialLink::<_, 128>::new(bus.port(0).unwrap());
        let mut b = SerialLink::<_, 128>::new(bus.port(1).unwrap());
        let m = Message::<4>::Heartbeat(Heartbeat {
            vehicle: 0,
            step: 3,
        });
        let mut buf = [0u8; 16];
        let frame = m.encode(&mut buf).unwrap();
        a.send(frame).unwrap();
        assert_eq!(a.recv(), Ok(None));
        assert_eq!(b.recv(), Ok(Some(frame)));
        assert_eq!(b.recv(), Ok(None));
    }
}
