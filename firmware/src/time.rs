//! Time base of the runtime: milliseconds from a monotonic clock.
//!
//! Boards implement [`TimeBase`] over their timer (a SysTick counter, an RTC, the
//! monotonic clock of an OS). Two implementations come with the crate, for tests and
//! simulations: [`StepClock`] advances by a fixed amount on every read, and
//! [`CellClock`] reads a `Cell` that the caller advances (several vehicles can share
//! one).
//!
//! Invariants: the runtime relies on `now_ms` never decreasing; every duration it
//! computes saturates, so a clock that jumps back only delays deadlines, never
//! panics.

use core::cell::Cell;

/// A monotonic millisecond clock.
pub trait TimeBase {
    /// Milliseconds since an arbitrary epoch; never decreases.
    fn now_ms(&mut self) -> u64;
}

impl<T: TimeBase + ?Sized> TimeBase for &mut T {
    fn now_ms(&mut self) -> u64 {
        (**self).now_ms()
    }
}

/// A clock that reads `now` and then advances by `step_ms` on every read.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct StepClock {
    now: u64,
    step_ms: u64,
}

impl StepClock {
    /// Starts at `start_ms`, advancing `step_ms` per read.
    pub const fn new(start_ms: u64, step_ms: u64) -> Self {
        Self {
            now: start_ms,
            step_ms,
        }
    }
}

impl TimeBase for StepClock {
    fn now_ms(&mut self) -> u64 {
        let t = self.now;
        self.now = self.now.saturating_add(self.step_ms);
        t
    }
}

/// A clock reading a shared cell that the caller advances.
#[derive(Debug, Clone, Copy)]
pub struct CellClock<'a> {
    now: &'a Cell<u64>,
}

impl<'a> CellClock<'a> {
    /// Reads `now`.
    pub const fn new(now: &'a Cell<u64>) -> Self {
        Self { now }
    }
}

impl TimeBase for CellClock<'_> {
    fn now_ms(&mut self) -> u64 {
        self.now.get()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn clocks_advance_as_documented() {
        let mut c = StepClock::new(5, 2);
        assert_eq!([c.now_ms(), c.now_ms(), c.now_ms()], [5, 7, 9]);
        let mut top = StepClock::new(u64::MAX, 1);
        assert_eq!([top.now_ms(), top.now_ms()], [u64::MAX, u64::MAX]);
        let t = Cell::new(3);
        let (mut a, mut b) = (CellClock::new(&t), CellClock::new(&t));
        t.set(10);
        assert_eq!((a.now_ms(), b.now_ms()), (10, 10));
    }
}
