//! Determinism: the filter is a pure function of its inputs and the RNG seed.
//!
//! Same seed -> bit-identical filter state (every state component and log-weight,
//! compared as bits) and the same RNG position after a sequence of init / update /
//! resample (both schemes) / roughen / resample_if_needed / reinitialize steps;
//! different seed -> different state. The scratch buffer's old contents must not
//! matter ("its contents between calls mean nothing").

use cosearch_core::{
    Domain, FilterConfig, FilterScratch, ParticleFilter, Prior, Resampler, Rng, State,
};
use cosearch_tests::filter_ref::FilterSnapshot;

const CAP: usize = 1024;
const NP: usize = 1000;
type Pf = ParticleFilter<CAP, 2>;

fn field() -> Domain<2> {
    Domain::new([0.0, 0.0], [40.0, 40.0]).unwrap()
}

/// The same sequence of calls, driven by `seed`; a snapshot after every step.
fn trace(seed: u64, scratch: &mut FilterScratch<CAP>) -> (Vec<FilterSnapshot>, u32) {
    let d = field();
    let mut rng = Rng::new(seed);
    let uniform = Prior::Uniform {
        lo: State::<2>::new(0.0, 0.0),
        hi: State::<2>::new(40.0, 40.0),
    };
    let mut f = Box::new(Pf::new(d, FilterConfig::default(), NP, &uniform, &mut rng).unwrap());
    let mut snaps = vec![FilterSnapshot::of(&f)];
    let fixes = [(27.0f32, 12.0f32), (25.0, 14.0), (26.5, 12.5)];
    for (i, &(x, y)) in fixes.iter().enumerate() {
        let z = State::<2>::new(x, y);
        f.update(|s| -0.5 * (s - z).norm_squared() / 9.0, scratch)
            .unwrap();
        snaps.push(FilterSnapshot::of(&f));
        let scheme = if i.is_multiple_of(2) {
            Resampler::Systematic
        } else {
            Resampler::Residual
        };
        f.resample(scheme, &mut rng, scratch);
        snaps.push(FilterSnapshot::of(&f));
        f.roughen(&mut rng);
        snaps.push(FilterSnapshot::of(&f));
    }
    // A bearing-like update, then the automatic path.
    f.update(
        |s| -((s[1] - 5.0).atan2(s[0] - 5.0) - 0.45).powi(2) / 0.0005,
        scratch,
    )
    .unwrap();
    let did = f.resample_if_needed(&mut rng, scratch);
    assert!(did, "the sequence is built to trigger resampling");
    snaps.push(FilterSnapshot::of(&f));
    // Redraw from a Gaussian prior (folded at the walls) and go once more.
    let gauss = Prior::Gaussian {
        mean: State::<2>::new(3.0, 20.0),
        std: State::<2>::new(4.0, 2.0),
    };
    f.reinitialize(NP - 10, &gauss, &mut rng).unwrap();
    snaps.push(FilterSnapshot::of(&f));
    f.update(|s| -0.1 * s[0], scratch).unwrap();
    f.resample(Resampler::Residual, &mut rng, scratch);
    f.roughen(&mut rng);
    snaps.push(FilterSnapshot::of(&f));
    (snaps, rng.next_u32())
}

#[test]
fn same_seed_gives_bit_identical_state_at_every_step() {
    let mut s1 = Box::new(FilterScratch::<CAP>::new());
    let mut s2 = Box::new(FilterScratch::<CAP>::new());
    for seed in [0, 1, 42, u64::MAX] {
        let (a, ra) = trace(seed, &mut s1);
        let (b, rb) = trace(seed, &mut s2);
        assert_eq!(a.len(), b.len());
        for (step, (x, y)) in a.iter().zip(&b).enumerate() {
            assert!(x == y, "seed {seed}: state differs after step {step}");
        }
        assert_eq!(ra, rb, "seed {seed}: the RNG ends at the same position");
    }
}

#[test]
fn scratch_contents_do_not_matter() {
    // `dirty` has just served a run with another seed and an entropy query (which
    // leaves a permutation of particle indices in it); `fresh` is zeroed.
    let mut dirty = Box::new(FilterScratch::<CAP>::new());
    let _ = trace(777, &mut dirty);
    let d = field();
    let prior = Prior::Uniform {
        lo: State::<2>::new(0.0, 0.0),
        hi: State::<2>::new(40.0, 40.0),
    };
    let g = Pf::new(d, FilterConfig::default(), NP, &prior, &mut Rng::new(3)).unwrap();
    g.entropy(0.5, &mut dirty).unwrap();
    let mut fresh = Box::new(FilterScratch::<CAP>::new());
    assert_eq!(trace(5, &mut dirty), trace(5, &mut fresh));
}

#[test]
fn cloning_filter_and_rng_forks_identical_futures() {
    let d = field();
    let mut rng = Rng::new(9);
    let prior = Prior::Uniform {
        lo: State::<2>::new(5.0, 5.0),
        hi: State::<2>::new(35.0, 35.0),
    };
    let mut f = Box::new(Pf::new(d, FilterConfig::default(), NP, &prior, &mut rng).unwrap());
    let mut scratch = Box::new(FilterScratch::<CAP>::new());
    f.update(|s| -0.05 * (s[0] - 20.0).abs(), &mut scratch)
        .unwrap();
    let mut g = f.clone();
    let mut rng2 = rng.clone();
    f.resample(Resampler::Residual, &mut rng, &mut scratch);
    f.roughen(&mut rng);
    g.resample(Resampler::Residual, &mut rng2, &mut scratch);
    g.roughen(&mut rng2);
    assert_eq!(FilterSnapshot::of(&f), FilterSnapshot::of(&g));
    assert_eq!(rng.next_u32(), rng2.next_u32());
}

#[test]
fn different_seeds_give_different_states() {
    let mut s = Box::new(FilterScratch::<CAP>::new());
    let (a, _) = trace(1, &mut s);
    let (b, _) = trace(2, &mut s);
    // Every step that draws randomness (init, resample, roughen, reinitialize)
    // depends on the seed, so no snapshot after the first coincides.
    for (step, (x, y)) in a.iter().zip(&b).enumerate() {
        assert!(x != y, "step {step}: seeds 1 and 2 gave the same state");
        assert_ne!(x.state_bits, y.state_bits, "step {step}: same particles");
    }
    // And not by a trivial relabelling: the particle clouds themselves differ.
    let last = |t: &[FilterSnapshot]| {
        let mut v = t.last().unwrap().state_bits.clone();
        v.sort();
        v
    };
    assert_ne!(last(&a), last(&b));
}

#[test]
fn three_dimensional_state_is_deterministic_too() {
    // A third axis (e.g. a beacon's orientation) rides along; the same rules apply.
    let run = |seed: u64| {
        let d = Domain::new([0.0, 0.0, -3.0], [40.0, 40.0, 3.0]).unwrap();
        let mut rng = Rng::new(seed);
        let prior = Prior::Uniform {
            lo: State::<3>::new(0.0, 0.0, -3.0),
            hi: State::<3>::new(40.0, 40.0, 3.0),
        };
        let mut f =
            ParticleFilter::<256, 3>::new(d, FilterConfig::default(), 200, &prior, &mut rng)
                .unwrap();
        let mut scratch = FilterScratch::<256>::new();
        for _ in 0..3 {
            f.update(|s| -0.1 * (s[0] - 20.0).powi(2) - s[2].abs(), &mut scratch)
                .unwrap();
            f.resample(Resampler::Systematic, &mut rng, &mut scratch);
            f.roughen(&mut rng);
        }
        (FilterSnapshot::of(&f), rng.next_u32())
    };
    assert_eq!(run(3), run(3));
    assert_ne!(run(3).0, run(4).0);
}
