//! Team masks: vehicle `i` is bit `i` of a `u32`, the form every set of
//! vehicles takes in core and the firmware (teammates heard, lost, pinned,
//! suspect).
//!
//! Invariant: total functions: an id from 32 on has no bit (the masks hold at
//! most 32 vehicles, which the capacity checks keep), and nothing panics.

/// The bit of vehicle `i` (0 from `i` = 32 on).
#[inline]
pub fn bit(i: usize) -> u32 {
    u32::try_from(i)
        .ok()
        .and_then(|i| 1u32.checked_shl(i))
        .unwrap_or(0)
}

/// The bits of a team of `n`: vehicles `0..n` (all 32 from `n` = 32 on).
#[inline]
pub fn team(n: usize) -> u32 {
    u32::try_from(n)
        .ok()
        .and_then(|n| 1u32.checked_shl(n))
        .map_or(u32::MAX, |b| b - 1)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn bits_and_teams_stop_at_32() {
        assert_eq!(bit(0), 1);
        assert_eq!(bit(31), 1 << 31);
        assert_eq!(bit(32), 0);
        assert_eq!(bit(usize::MAX), 0);
        assert_eq!(team(0), 0);
        assert_eq!(team(3), 0b111);
        assert_eq!(team(32), u32::MAX);
        assert_eq!(team(usize::MAX), u32::MAX);
        for n in 0..40 {
            assert_eq!(team(n), (0..n).fold(0, |m, i| m | bit(i)), "{n}");
        }
    }
}
