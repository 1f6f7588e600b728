//! A fixed-capacity memo of MI values keyed by the sensor positions they were
//! computed for.
//!
//! Within one planning step the particle set does not change, so `I(z; theta)` at a
//! position and `I(z_a, z_b; theta)` at a pair of positions are pure functions of
//! those positions. Algorithm 1 revisits the same points across blocks, sweeps and
//! rounds (the coarse grid over a control box is the same every round, and controls
//! sit on the box's corners most of the time), so an exact-match memo saves those
//! evaluations without changing any result.
//!
//! Invariants: a hit returns exactly the value stored for bit-identical positions
//! of the same kind (single or pair) since the last [`MiMemo::clear`]; the memo is a
//! cache, so when its probe window is full a new entry replaces the one in its home slot
//! (never a wrong answer, only a recomputation). `M` is a power of two (checked at
//! compile time). A slot is 20 bytes (key and value, no generation counter):
//! clearing wipes the keys, O(M), 4 KiB at M = 256, far less work than one MI.
//! NaN coordinates are keyed as the canonical NaN, so no key is `EMPTY` (the
//! marker of a free slot).

/// Positions of one memoized term: `[a_x, a_y, b_x, b_y]` as f32 bits; a single
/// term's `b` is the all-ones NaN pattern, which no coordinate has (NaNs are keyed
/// as the canonical NaN).
type Key = [u32; 4];

/// The key of an empty slot: the all-ones pattern everywhere, which no term's `a` has.
const EMPTY: Key = [u32::MAX; 4];

/// A coordinate's key bits: NaN as the canonical NaN.
fn bits(x: f32) -> u32 {
    if x.is_nan() {
        f32::NAN.to_bits()
    } else {
        x.to_bits()
    }
}

/// Slots probed from a key's home slot before one is replaced.
const PROBES: usize = 8;

/// Exact-match memo of up to `M` MI values (see the module docs).
#[derive(Debug, Clone)]
pub struct MiMemo<const M: usize> {
    /// [`EMPTY`] for a free slot.
    keys: [Key; M],
    values: [f32; M],
    hits: u32,
    misses: u32,
}

impl<const M: usize> Default for MiMemo<M> {
    fn default() -> Self {
        Self::new()
    }
}

impl<const M: usize> MiMemo<M> {
    const CAPACITY_OK: () = assert!(M.is_power_of_two() && M >= PROBES);

    /// An empty memo.
    pub const fn new() -> Self {
        let () = Self::CAPACITY_OK;
        Self {
            keys: [EMPTY; M],
            values: [0.0; M],
            hits: 0,
            misses: 0,
        }
    }

    /// Forgets every entry (the particle set changed).
    pub fn clear(&mut self) {
        self.keys.fill(EMPTY);
        self.hits = 0;
        self.misses = 0;
    }

    /// `(hits, misses)` since the last clear.
    pub fn stats(&self) -> (u32, u32) {
        (self.hits, self.misses)
    }

    /// The value for the single term at `a`, computing it with `f` on a miss.
    pub fn single(&mut self, a: [f32; 2], f: impl FnOnce() -> f32) -> f32 {
        self.get_or([bits(a[0]), bits(a[1]), u32::MAX, u32::MAX], f)
    }

    /// The value for the pair term at `(a, b)`, computing it with `f` on a miss.
    pub fn pair(&mut self, a: [f32; 2], b: [f32; 2], f: impl FnOnce() -> f32) -> f32 {
        // Every NaN is keyed as the canonical NaN, so no pair key is a single's
        // (whose `b` is the all-ones NaN pattern).
        self.get_or([bits(a[0]), bits(a[1]), bits(b[0]), bits(b[1])], f)
    }

    fn get_or(&mut self, key: Key, f: impl FnOnce() -> f32) -> f32 {
        let home = hash(&key) as usize & (M - 1);
        let mut victim = home;
        for p in 0..PROBES {
            let slot = (home + p) & (M - 1);
            if self.keys[slot] == EMPTY {
                victim = slot;
                break;
            }
            if self.keys[slot] == key {
                self.hits = self.hits.saturating_add(1);
                return self.values[slot];
            }
        }
        self.misses = self.misses.saturating_add(1);
        let v = f();
        self.keys[victim] = key;
        self.values[victim] = v;
        v
    }
}

/// FNV-1a over the key's words (cheap, and identical on every target).
fn hash(key: &Key) -> u32 {
    key.iter().fold(0x811c_9dc5u32, |h, &w| {
        w.to_le_bytes()
            .iter()
            .fold(h, |h, &b| (h ^ u32::from(b)).wrapping_mul(0x0100_0193))
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn hits_return_the_stored_value_and_clear_forgets() {
        let mut m = MiMemo::<16>::new();
        let mut calls = 0;
        let mut get = |m: &mut MiMemo<16>, a: f32| {
            m.single([a, 0.0], || {
                calls += 1;
                a * 2.0
            })
        };
        assert_eq!(get(&mut m, 1.0), 2.0);
        assert_eq!(get(&mut m, 1.0), 2.0);
        assert_eq!(m.stats(), (1, 1));
        m.clear();
        assert_eq!(get(&mut m, 1.0), 2.0);
        assert_eq!(calls, 2);
    }

    #[test]
    fn single_and_pair_keys_never_collide_and_a_full_memo_stays_correct() {
        let mut m = MiMemo::<8>::new();
        assert_eq!(m.single([1.0, 2.0], || 1.0), 1.0);
        assert_eq!(m.pair([1.0, 2.0], [0.0, 0.0], || 2.0), 2.0);
        assert_eq!(m.single([1.0, 2.0], || 9.0), 1.0);
        // The all-ones NaN pattern, in `a` or `b`, is keyed like any NaN: never empty.
        let ones = f32::from_bits(u32::MAX);
        assert_eq!(m.single([ones, ones], || 3.0), 3.0);
        assert_eq!(m.single([f32::NAN, f32::NAN], || 4.0), 3.0);
        assert_eq!(m.pair([ones, ones], [ones, ones], || 5.0), 5.0);
        assert_eq!(m.pair([f32::NAN; 2], [f32::NAN; 2], || 6.0), 5.0);
        // Far more keys than slots: every answer is still the one for its key.
        for round in 0..3 {
            for k in 0..100 {
                let x = k as f32;
                assert_eq!(m.pair([x, 1.0], [2.0, x], || x + 0.5), x + 0.5, "{round}");
            }
        }
    }
}
