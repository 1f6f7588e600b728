//! Working memory of the MI engine: 6 bytes a particle and `W` work floats.
//!
//! Invariant: what a session keeps between calls (the first vehicle's side of the
//! fast pairwise path) is dropped whenever the arrays are lent to the filter or
//! to another session, so it never outlives the particles it was computed on.

use super::DEFAULT_WORK;
use crate::filter::FilterScratch;

/// Working memory for MI evaluations over up to N particles: `6 N + 4 W + 20`
/// bytes for an even N (2 more of padding for an odd one).
///
/// Per particle it holds only what the fast pairwise path keeps between calls (the
/// first vehicle's packed grid coordinates and sort order, 6 bytes, in the arrays
/// the filter works in between evaluations); the weights are the filter's own, and
/// every prediction is computed in batches of `CHUNK` (64) as it is used. The `W`
/// work floats are carved per call: what each path needs is
/// [`Mi::single_work_floats`](super::Mi::single_work_floats),
/// [`Mi::pair_work_floats`](super::Mi::pair_work_floats) and
/// [`Mi::joint_work_floats`](super::Mi::joint_work_floats), and a call that needs
/// more is an `Err` ([`MiError::ScratchTooSmall`](super::MiError::ScratchTooSmall)),
/// never a truncation.
#[derive(Debug, Clone)]
pub struct MiScratch<const N: usize, const W: usize = DEFAULT_WORK> {
    /// The fast pairwise side: `words` hold each particle's packed a-coordinate in
    /// the low half and b-coordinate in the high half, `counts` the particles of
    /// non-zero weight sorted by a-bin.
    pub(super) shared: FilterScratch<N>,
    /// Per-bin arrays, prediction batches and the joint MI's predictions.
    pub(super) work: [f32; W],
    /// Whose first-vehicle side of the fast pairwise path `shared` holds (only ever
    /// set inside an [`MiSession`], whose filter cannot change).
    pub(super) side: Option<PairSide>,
}

/// The first vehicle's half of the fast pairwise path, held in [`MiScratch`]: the
/// position it was computed for (f32 bits), the particles of non-zero weight and
/// `sum_k w_k c(psi_a,k)`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(super) struct PairSide {
    pub(super) key: [u32; 2],
    pub(super) h_a: f32,
    /// At most N, which the u16 `order` indices already bound.
    pub(super) m: u16,
}

impl<const N: usize, const W: usize> MiScratch<N, W> {
    /// Zeroed scratch.
    pub const fn new() -> Self {
        Self {
            shared: FilterScratch::new(),
            work: [0.0; W],
            side: None,
        }
    }

    /// The filter's scratch, carved from this one: an agent fuses and plans at
    /// different times, so one set of arrays serves both (saving `6 N` bytes).
    /// Whatever an MI session had kept here is forgotten.
    pub fn filter_scratch(&mut self) -> &mut FilterScratch<N> {
        self.side = None;
        &mut self.shared
    }
}

impl<const N: usize, const W: usize> Default for MiScratch<N, W> {
    fn default() -> Self {
        Self::new()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn scratch_size_is_as_documented() {
        // Per particle a word and a u16 (6 N), the work (4 W) and the pairwise
        // side's key (20 bytes with its Option): the mission's, N = 1000 with the
        // 64-bin pair grid's 1 344 floats, is 11 396 bytes.
        assert_eq!(core::mem::size_of::<MiScratch<1000, 1344>>(), 11_396);
        assert_eq!(
            core::mem::size_of::<MiScratch<1000, 1344>>(),
            6 * 1000 + 4 * 1344 + 20
        );
    }
}
