//! Resampling: turning a weighted particle set into an equally weighted one.
//!
//! Both schemes first compute a copy count per particle (`counts`, summing to the
//! output size n), then [`apply_counts`] rearranges the states in place, so no second
//! particle array is needed.
//!
//! - **Residual** (the paper, Sec. III.B, after Carpenter et al.): particle k gets
//!   `floor(n w_k)` deterministic copies; the remaining `r = n - sum floor(n w_k)` are
//!   drawn multinomially from the residual weights `n w_k - floor(n w_k)`.
//! - **Systematic**: one uniform `u0` in [0, 1); particle k gets the number of points
//!   `(j + u0) / n`, j = 0..n, that fall in its slice of the cumulative weights.
//!
//! Invariants: both are unbiased (`E[count_k] = n w_k`); a zero-weight particle gets
//! no copy; counts always sum to exactly n, whatever f32 rounding does.

use crate::rng::Rng;

/// Which resampling scheme the filter uses.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub enum Resampler {
    /// Deterministic floor copies plus a multinomial residual (the paper's choice).
    #[default]
    Residual,
    /// Systematic (stratified with one shared offset) resampling; lowest variance.
    Systematic,
}

/// Index of the last strictly positive weight, if any.
fn last_positive(weights: &[f32]) -> Option<usize> {
    weights.iter().rposition(|&w| w > 0.0)
}

/// Systematic copy counts of normalized `weights` into `counts` (same length n),
/// with offset `u0` in [0, 1). All-zero weights give all copies to particle 0.
pub fn systematic_counts(weights: &[f32], u0: f32, counts: &mut [u16]) {
    let n = weights.len().min(counts.len());
    counts[..n].fill(0);
    let Some(last) = last_positive(&weights[..n]) else {
        if n > 0 {
            counts[0] = n as u16;
        }
        return;
    };
    let inv_n = 1.0 / n as f32;
    let mut k = 0;
    // `last` exists, so n > 0: the first weight is there.
    let mut cum = weights.first().copied().unwrap_or(0.0);
    for j in 0..n {
        let u = (j as f32 + u0) * inv_n;
        // Stop at `last`: rounding may leave the cumulative sum a hair below 1.
        while u >= cum && k < last {
            k += 1;
            // k <= last < n: always there.
            cum += weights.get(k).copied().unwrap_or(0.0);
        }
        if let Some(c) = counts.get_mut(k) {
            *c += 1;
        }
    }
}

/// Residual copy counts of normalized weights into `counts`, drawing the residual
/// from `rng`. `values` holds the weights on entry and the cumulative residual
/// weights on return (each weight is read before its slot is overwritten), so no
/// second array is needed.
pub fn residual_counts(values: &mut [f32], rng: &mut Rng, counts: &mut [u16]) {
    let n = values.len().min(counts.len());
    let Some(last) = last_positive(&values[..n]) else {
        counts[..n].fill(0);
        if n > 0 {
            counts[0] = n as u16;
        }
        return;
    };
    let nf = n as f32;
    let mut assigned = 0usize;
    let mut cum = 0.0f32;
    for k in 0..n {
        let expected = nf * values[k];
        let whole = floor_count(expected, n);
        counts[k] = whole;
        assigned += usize::from(whole);
        cum += (expected - f32::from(whole)).max(0.0);
        values[k] = cum;
    }
    // f32 rounding of the weights can, in principle, give one floor copy too many.
    let mut k = n;
    while assigned > n && k > 0 {
        k -= 1;
        if counts[k] > 0 {
            counts[k] -= 1;
            assigned -= 1;
        }
    }
    let total = cum;
    for _ in assigned..n {
        let x = rng.uniform() * total;
        let pick = values[..n].partition_point(|&c| c <= x);
        // x can round up to `total`; the last positive particle takes that draw.
        counts[pick.min(last)] += 1;
    }
}

/// floor(x) as a copy count, for x in [0, n] (NaN and negatives give 0).
fn floor_count(x: f32, n: usize) -> u16 {
    if x >= 1.0 {
        (crate::math::floor(x) as usize).min(n) as u16
    } else {
        0
    }
}

/// Rearranges `states` in place so that particle k appears `counts[k]` times.
/// Requires `sum(counts) == states.len()`; on any other total it does the best it
/// can without panicking (surplus copies are dropped, missing slots keep their state).
pub fn apply_counts<T: Copy>(states: &mut [T], counts: &[u16]) {
    let n = states.len().min(counts.len());
    let mut hole = 0;
    for k in 0..n {
        for _ in 1..counts[k] {
            while hole < n && counts[hole] != 0 {
                hole += 1;
            }
            if hole >= n {
                return;
            }
            // Holes before k are already consumed; holes after k are dead particles
            // whose state is about to be replaced, so overwriting them is safe.
            states[hole] = states[k];
            hole += 1;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn systematic_counts_sum_to_n_and_skip_zero_weights() {
        let w = [0.0, 0.5, 0.0, 0.25, 0.25, 0.0];
        let mut c = [0u16; 6];
        for u0 in [0.0, 0.3, 0.999_999] {
            systematic_counts(&w, u0, &mut c);
            assert_eq!(c.iter().map(|&x| usize::from(x)).sum::<usize>(), 6);
            assert_eq!((c[0], c[2], c[5]), (0, 0, 0));
            assert_eq!(c[1], 3);
        }
    }

    #[test]
    fn residual_gives_floor_copies() {
        let mut c = [0u16; 3];
        let mut rng = Rng::new(5);
        for _ in 0..100 {
            let mut w = [0.55, 0.05, 0.4];
            residual_counts(&mut w, &mut rng, &mut c);
            assert_eq!(c.iter().map(|&x| usize::from(x)).sum::<usize>(), 3);
            assert!(c[0] >= 1 && c[2] >= 1);
        }
    }

    #[test]
    fn apply_counts_reproduces_multiset() {
        let mut s = [10, 11, 12, 13, 14];
        let counts = [0, 3, 0, 2, 0];
        apply_counts(&mut s, &counts);
        let mut sorted = s;
        sorted.sort_unstable();
        assert_eq!(sorted, [11, 11, 11, 13, 13]);
    }
}
