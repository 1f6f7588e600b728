//! Pairwise MI `I(z_i, z_j; theta)` on the Q x Q grid (Eq. 21's term): the direct
//! O(N Q^2) sum, and the fast sweep that never holds the grid (see the module
//! docs of [`super`]).
//!
//! Invariants: the sweep holds at most `min(2 R + 1, Q)` pending rows; the first
//! vehicle's side it keeps in the scratch is reused only for bit-identical
//! positions within one session.

use super::entropy::{neg_p_ln_p, row_integral, AxisSum};
use super::predict::{for_each_pair_prediction, for_each_prediction_and_word};
use super::quadrature::Deposit;
use super::scratch::PairSide;
use super::single::grid_entropy;
use super::{cut, split_mut, Mi, MiResult, MiScratch, CHUNK};
use crate::filter::{FilterScratch, ParticleFilter};
use crate::sensor::{NoiseModel, Sensor};
use nalgebra::Vector2;

impl<S: Sensor, const QMAX: usize, const TAPS: usize> Mi<'_, S, QMAX, TAPS> {
    pub(super) fn pair_direct<const N: usize, const D: usize, const W: usize>(
        &self,
        filter: &ParticleFilter<N, D>,
        a: &Vector2<f32>,
        b: &Vector2<f32>,
        scratch: &mut MiScratch<N, W>,
    ) -> MiResult {
        let noise = self.noise();
        let q = self.quad.bins();
        let (cells, rest) = split_mut(&mut scratch.work, q);
        let (batch_a, rest) = split_mut(rest, CHUNK);
        let batch_b = split_mut(rest, CHUNK).0;
        // The predictions are made again for each row: O(N Q) of them against the
        // O(N Q^2) kernel evaluations, and no per-particle array.
        let mut h_cond = 0.0f32;
        for_each_pair_prediction(
            self.sensor,
            [a, b],
            filter,
            [batch_a, batch_b],
            |w, pa, pb| {
                h_cond += w * (noise.conditional_entropy(pa) + noise.conditional_entropy(pb));
            },
        );
        let (hw, correct) = (self.quad.bin_width(), self.quad.end_corrected());
        let returned = self.quad.returned_bins();
        let cells = &mut cells[..returned.min(q)];
        let censored = noise.censor().is_some();
        // Row qa of the returned bins, then (for a censored model) row `returned`:
        // "no return" at a. Each row is its density along b over the returned
        // bins, plus its cell of "no return" at b.
        let mut rows = AxisSum::new();
        let mut none = 0.0f32;
        for qa in 0..returned + usize::from(censored) {
            cells.fill(0.0);
            let (mut row_floor, mut row_none) = (0.0f32, 0.0f32);
            for_each_pair_prediction(
                self.sensor,
                [a, b],
                filter,
                [batch_a, batch_b],
                |w, pa, pb| {
                    let at_a = if qa < returned {
                        self.density_at(qa, pa)
                    } else {
                        noise.atom(pa)
                    };
                    let r = w * at_a;
                    row_floor += r * noise.floor(pb);
                    if censored {
                        row_none += r * noise.atom(pb);
                    }
                    for (qb, cell) in cells.iter_mut().enumerate() {
                        *cell += r * self.peak_at(qb, pb);
                    }
                },
            );
            let mut row = AxisSum::new();
            for &p in cells.iter() {
                row.push(neg_p_ln_p(row_floor + p));
            }
            let value = row.integral(hw, correct) + neg_p_ln_p(row_none);
            if qa < returned {
                rows.push(value);
            } else {
                none = value;
            }
        }
        MiResult::new(rows.integral(hw, correct) + none, h_cond)
    }

    /// The first vehicle's side of the fast pairwise path from `a`, kept in `scratch`
    /// ([`PairSide`]): each particle's packed a-coordinate (in the low half of its
    /// word) and the particles of non-zero weight counting-sorted by a-bin (stable,
    /// so each bin keeps particle order). Skipped when the scratch already holds the
    /// side of these exact position bits (a session keeps the filter borrowed, so
    /// the particles are the same).
    pub(super) fn fill_pair_side<const N: usize, const D: usize, const W: usize>(
        &self,
        filter: &ParticleFilter<N, D>,
        a: &Vector2<f32>,
        scratch: &mut MiScratch<N, W>,
    ) -> PairSide {
        let key = [a[0].to_bits(), a[1].to_bits()];
        if let Some(side) = scratch.side.filter(|s| s.key == key) {
            return side;
        }
        let quad = self.pair_quad;
        let noise = self.noise();
        let MiScratch {
            shared:
                FilterScratch {
                    words,
                    counts: order,
                },
            work,
            ..
        } = scratch;
        let weights = filter.weights();
        let mut h_a = 0.0f32;
        let batch = split_mut(work, CHUNK).0;
        for_each_prediction_and_word(self.sensor, a, filter, batch, words, |w, pa, word| {
            h_a += w * noise.conditional_entropy(pa);
            *word = u32::from(quad.pack(quad.coordinate(pa)));
        });

        // Counting sort by key (`Quadrature::packed_key`): `slots[k]` counts key k,
        // then is where its run starts, then its fill cursor (integers below 2^24
        // are exact in f32).
        let slots = split_mut(work, quad.bins() + 1).0;
        slots.fill(0.0);
        let live = || {
            weights
                .iter()
                .zip(words.iter())
                .enumerate()
                .filter(|(_, (&w, _))| w > 0.0)
                .map(|(i, (_, &word))| (i, quad.packed_key(word as u16)))
        };
        for (_, k) in live() {
            if let Some(s) = slots.get_mut(k) {
                *s += 1.0;
            }
        }
        let mut m = 0.0f32;
        for s in slots.iter_mut() {
            let count = *s;
            *s = m;
            m += count;
        }
        for (i, k) in live() {
            // Keys are at most Q and each particle gets its own slot below m <= n.
            if let Some(s) = slots.get_mut(k) {
                if let Some(o) = order.get_mut(*s as usize) {
                    *o = i as u16;
                }
                *s += 1.0;
            }
        }
        let side = PairSide {
            key,
            h_a,
            m: m as u16,
        };
        scratch.side = Some(side);
        side
    }

    pub(super) fn pair_fast<const N: usize, const D: usize, const W: usize>(
        &self,
        filter: &ParticleFilter<N, D>,
        a: &Vector2<f32>,
        b: &Vector2<f32>,
        scratch: &mut MiScratch<N, W>,
    ) -> MiResult {
        let PairSide { m, h_a, .. } = self.fill_pair_side(filter, a, scratch);
        let quad = self.pair_quad;
        let noise = self.noise();
        let (q, r) = (quad.bins(), quad.radius());
        let periodic = quad.domain().periodic;
        let (before, after) = ring_window(q, r, periodic);
        let height = (before + after + 1).min(q);
        let MiScratch {
            shared:
                FilterScratch {
                    words,
                    counts: order,
                },
            work,
            ..
        } = scratch;
        let weights = filter.weights();
        // The work holds `pair_work_floats` = (H + 8) Q floats (checked by the caller).
        let (marg_a, rest) = split_mut(work, q);
        let (marg_b, rest) = split_mut(rest, q);
        let (dm, rest) = split_mut(rest, q);
        let (dv, rest) = split_mut(rest, q);
        let (rows, rest) = split_mut(rest, height * q);
        let bank = split_mut(rest, 4 * q).0;

        // p(z_a, z_b) = S(a, b) + A(a) + B(b) + C, splitting each density into peak
        // and floor: S = sum w g g, A = sum w f_b g_a, B = sum w f_a g_b, C = sum w f_a f_b.
        // Pass 1: the separable terms, the b half of H(z | theta) (the side holds the
        // a half) and each particle's packed b coordinate, into its word's high half.
        // f_a is the floor at the packed a-coordinate, as every term here sees it.
        let (mut h_b, mut c) = (0.0f32, 0.0f32);
        {
            let mut dep_a = Deposit::new(&mut *dm, &mut *dv);
            let (mb, rest) = split_mut(bank, q);
            let (vb, batch) = split_mut(rest, q);
            let mut dep_b = Deposit::new(mb, vb);
            for_each_prediction_and_word(self.sensor, b, filter, batch, words, |w, pb, word| {
                let xa = *word as u16;
                let (fb, cb) = noise.floor_and_entropy(pb);
                let wfa = w * noise.floor(quad.packed_measurement(xa));
                h_b += w * cb;
                c += wfa * fb;
                dep_a.put_packed(quad, xa, w * fb);
                let xb = quad.pack(quad.coordinate(pb));
                dep_b.put_packed(quad, xb, wfa);
                *word = u32::from(xa) | u32::from(xb) << 16;
            });
            dep_a.convolve_into(quad, 0, marg_a);
            dep_b.convolve_into(quad, 0, marg_b);
        }
        let h_cond = h_a + h_b;
        let words: &[u32] = words;
        // The sorted particles, and the run of those whose a-key is k.
        let sorted = order.get(..usize::from(m)).unwrap_or(&[]);
        let key_of = |i: u16| {
            words
                .get(usize::from(i))
                .map_or(0, |&word| quad.packed_key(word as u16))
        };
        let mut runs = Runs::new(sorted);
        // The key of a-bin s: j + 1 on a bounded Z (bins -1 to Q - 1 hold
        // particles), s mod Q on a periodic one.
        let key_of_bin = |s: isize| {
            if periodic {
                Some(s.rem_euclid((q as isize).max(1)) as usize)
            } else if (-1..q as isize).contains(&s) {
                Some((s + 1) as usize)
            } else {
                None
            }
        };

        // Pass 2, bin by bin along a. Bin s's deposit along b takes the upper linear
        // a-weight of each particle of bin s - 1, then the lower one of each of bin
        // s; the a-variance share goes to a second deposit, as in the 1-D path. Its b
        // densities are computed once and scattered into the pending rows within R
        // (a ring of H rows). A row's entropy is summed once its last bin is in.
        rows.fill(0.0);
        let (mut dep, mut dep_var) = deposit_pair(bank, q);
        let taps = quad.kernel_taps();
        let (hw, correct) = (quad.bin_width(), quad.end_corrected());
        let mut out = AxisSum::new();
        let mut closed = 0usize;
        let returned = quad.returned_bins();
        let mut close = |qa: usize, rows: &mut [f32]| {
            // Row qa of the ring and its marginal: there for every qa < Q.
            // H >= 1 (Q >= MIN_BINS); `max` spares the division-by-zero path.
            let from = (qa % height.max(1)) * q;
            let (Some(row), Some(&ma)) = (rows.get_mut(from..from + q), marg_a.get(qa)) else {
                return;
            };
            // Only the returned bins are readings (all Q but for a censored model).
            if qa < returned {
                let base = ma + c;
                let row = &mut row[..returned.min(q)];
                for (v, &mb) in row.iter_mut().zip(cut(&marg_b[..], q)) {
                    *v = neg_p_ln_p(*v + base + mb);
                }
                out.push(row_integral(row, hw, correct));
            }
            row.fill(0.0);
        };
        // A periodic Z starts R bins early, so the rows of the first bins have every
        // bin within reach before they close.
        let (first, last) = if periodic {
            (-(before as isize), (q - 1 + after) as isize)
        } else {
            (-1, q as isize)
        };
        for s in first..=last {
            for (bin, upper) in [(s - 1, true), (s, false)] {
                let Some(k) = key_of_bin(bin) else {
                    continue;
                };
                for &i in runs.get(k, key_of) {
                    let i = usize::from(i);
                    // Sorted particle indices, each below n <= N.
                    let (Some(&w), Some(&word)) = (weights.get(i), words.get(i)) else {
                        continue;
                    };
                    let fa = quad.unpack_split(word as u16).1;
                    let ga = fa * (1.0 - fa);
                    let wa = if upper { fa * w } else { (1.0 - fa) * w };
                    let (j, fb) = quad.unpack_split((word >> 16) as u16);
                    Deposit::put_split_each(
                        [&mut dep, &mut dep_var],
                        q,
                        periodic,
                        (j, fb, fb * (1.0 - fb)),
                        [wa, wa * ga],
                    );
                }
            }
            let lo = (s - after as isize).max(0);
            let hi = (s + before as isize).min(q as isize - 1);
            if lo <= hi {
                // The bin's b densities once, then each pending row takes its kernel
                // share of them as one contiguous run.
                let support = dep.support(quad);
                let densities = support
                    .and_then(|(b0, b1)| Some((b0, dm.get_mut(b0..=b1)?, dv.get_mut(b0..=b1)?)));
                if let Some((b0, dm, dv)) = densities {
                    dep.convolve_into(quad, b0, dm);
                    dep_var.convolve_into(quad, b0, dv);
                    for qa in lo as usize..=hi as usize {
                        let t = (qa as isize - s).unsigned_abs();
                        let from = (qa % height.max(1)) * q + b0;
                        // qa, qb < Q and t <= R: all there.
                        let (Some(row), Some(&[p, cv])) =
                            (rows.get_mut(from..from + dm.len()), taps.get(t))
                        else {
                            continue;
                        };
                        for (r, (&m, &v)) in row.iter_mut().zip(dm.iter().zip(dv.iter())) {
                            *r += p * m - cv * v;
                        }
                    }
                }
            }
            // Rows whose window [qa - R, qa + after] is now all in.
            while closed < q && (closed + after) as isize <= s {
                close(closed, rows);
                closed += 1;
            }
            dep.clear();
            dep_var.clear();
        }
        while closed < q {
            close(closed, rows);
            closed += 1;
        }
        let none = if noise.censor().is_some() {
            self.pair_no_return(filter, words, work)
        } else {
            0.0
        };
        MiResult::new(out.integral(hw, correct) + none, h_cond)
    }

    /// The fast pairwise path's "no return" terms for a censored model: the
    /// entropy of `p(z_a, none_b)` over the returned a-bins, of `p(none_a, z_b)`
    /// over the returned b-bins, and `-P ln P` of `P = p(none_a, none_b)`. Each
    /// 1-D density is a deposit of the particles' packed coordinates (`words`,
    /// as the sweep left them) weighted by the other side's atom, convolved as
    /// in the single MI. Needs `5 Q` work floats.
    fn pair_no_return<const N: usize, const D: usize>(
        &self,
        filter: &ParticleFilter<N, D>,
        words: &[u32],
        work: &mut [f32],
    ) -> f32 {
        let quad = self.pair_quad;
        let noise = self.noise();
        let q = quad.bins();
        let (ma, rest) = split_mut(work, q);
        let (va, rest) = split_mut(rest, q);
        let (mb, rest) = split_mut(rest, q);
        let (vb, rest) = split_mut(rest, q);
        let density = split_mut(rest, q).0;
        let mut dep_a = Deposit::new(ma, va);
        let mut dep_b = Deposit::new(mb, vb);
        let (mut floor_a, mut floor_b, mut both) = (0.0f32, 0.0f32, 0.0f32);
        for (&w, &word) in filter.weights().iter().zip(words) {
            if !(w > 0.0) {
                continue;
            }
            let (xa, xb) = (word as u16, (word >> 16) as u16);
            let (pa, pb) = (quad.packed_measurement(xa), quad.packed_measurement(xb));
            let (ta, tb) = (noise.atom(pa), noise.atom(pb));
            dep_a.put_packed(quad, xa, w * tb);
            dep_b.put_packed(quad, xb, w * ta);
            floor_a += w * noise.floor(pa) * tb;
            floor_b += w * noise.floor(pb) * ta;
            both += w * ta * tb;
        }
        let side = |dep: &Deposit<'_>, floor: f32, density: &mut [f32]| {
            let (lo, hi) = dep.support(quad).unwrap_or((1, 0));
            let window = density.get_mut(lo..=hi).unwrap_or(&mut []);
            dep.convolve_into(quad, lo, window);
            grid_entropy(quad, floor, window, lo)
        };
        side(&dep_a, floor_a, density) + side(&dep_b, floor_b, density) + neg_p_ln_p(both)
    }
}

/// The runs of one key in the pairwise sweep's sorted particles. The sweep asks for
/// keys in increasing order, each twice in a row (as bin s - 1's and as bin s's),
/// but where a periodic domain wraps: a run then starts where the one before it
/// ended and is scanned to its end, and any other key is found by bisection.
struct Runs<'a> {
    sorted: &'a [u16],
    /// The last key asked for and its run.
    last: Option<(usize, usize, usize)>,
}

impl<'a> Runs<'a> {
    fn new(sorted: &'a [u16]) -> Self {
        Self { sorted, last: None }
    }

    /// The particles of key `k` (`key_of` gives a particle's).
    fn get(&mut self, k: usize, key_of: impl Fn(u16) -> usize) -> &'a [u16] {
        let sorted = self.sorted;
        let (lo, hi) = match self.last {
            Some((last, lo, hi)) if last == k => (lo, hi),
            Some((last, _, end)) if last + 1 == k => {
                let len = sorted
                    .get(end..)
                    .unwrap_or(&[])
                    .iter()
                    .take_while(|&&i| key_of(i) == k)
                    .count();
                (end, end + len)
            }
            _ => (
                sorted.partition_point(|&i| key_of(i) < k),
                sorted.partition_point(|&i| key_of(i) <= k),
            ),
        };
        self.last = Some((k, lo, hi));
        sorted.get(lo..hi).unwrap_or(&[])
    }
}

/// Two deposits over Q bins each, carved from the first 4 Q floats of `bank`.
fn deposit_pair(bank: &mut [f32], q: usize) -> (Deposit<'_>, Deposit<'_>) {
    let (m, rest) = split_mut(bank, q);
    let (v, rest) = split_mut(rest, q);
    let (mv, vv) = split_mut(rest, q);
    (Deposit::new(m, v), Deposit::new(mv, split_mut(vv, q).0))
}

/// Rows before and after a bin that its kernel reaches in the pairwise sweep:
/// `(R, R)` on a bounded Z; on a periodic one `(R, min(R, Q - 1 - R))`, so a window
/// never holds a bin twice (R <= Q/2 there).
pub(super) fn ring_window(q: usize, r: usize, periodic: bool) -> (usize, usize) {
    if periodic {
        (r, r.min(q.saturating_sub(1 + r)))
    } else {
        (r, r)
    }
}
