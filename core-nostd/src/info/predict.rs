//! The particles' predicted measurements, made in batches as a path uses them
//! ([`Sensor::predict_all_for_mi`], the same bits as one by one), so no path
//! holds a prediction per particle.
//!
//! Invariant: each visits the particles of non-zero weight once, in order.

use crate::filter::ParticleFilter;
use crate::sensor::Sensor;
use nalgebra::Vector2;

/// Calls `f(w, psi)` for each particle of `filter` of non-zero weight, in order,
/// with its prediction from `at`, made in batches of `batch.len()`
/// ([`Sensor::predict_all_for_mi`], the same bits as one by one).
pub(super) fn for_each_prediction<S: Sensor, const N: usize, const D: usize>(
    sensor: &S,
    at: &Vector2<f32>,
    filter: &ParticleFilter<N, D>,
    batch: &mut [f32],
    mut f: impl FnMut(f32, f32),
) {
    let (states, weights) = (filter.states(), filter.weights());
    if batch.is_empty() {
        // No room for a batch (callers size the work so there is): one by one.
        for (s, &w) in states.iter().zip(weights) {
            if w > 0.0 {
                f(w, sensor.predict_for_mi(at, s));
            }
        }
        return;
    }
    let size = batch.len();
    for (states, weights) in states.chunks(size).zip(weights.chunks(size)) {
        sensor.predict_all_for_mi(at, states, batch);
        for (&w, &psi) in weights.iter().zip(batch.iter()) {
            if w > 0.0 {
                f(w, psi);
            }
        }
    }
}

/// [`for_each_prediction`] with each particle's word of the pairwise side:
/// `f(w, psi, word)`.
pub(super) fn for_each_prediction_and_word<S: Sensor, const N: usize, const D: usize>(
    sensor: &S,
    at: &Vector2<f32>,
    filter: &ParticleFilter<N, D>,
    batch: &mut [f32],
    words: &mut [u32],
    mut f: impl FnMut(f32, f32, &mut u32),
) {
    let (states, weights) = (filter.states(), filter.weights());
    if batch.is_empty() {
        // No room for a batch (callers size the work so there is): one by one.
        for ((s, &w), word) in states.iter().zip(weights).zip(words.iter_mut()) {
            if w > 0.0 {
                f(w, sensor.predict_for_mi(at, s), word);
            }
        }
        return;
    }
    let size = batch.len();
    let particles = states.chunks(size).zip(weights.chunks(size));
    for ((states, weights), words) in particles.zip(words.chunks_mut(size)) {
        sensor.predict_all_for_mi(at, states, batch);
        for ((&w, word), &psi) in weights.iter().zip(words.iter_mut()).zip(batch.iter()) {
            if w > 0.0 {
                f(w, psi, word);
            }
        }
    }
}

/// [`for_each_prediction`] for two vehicles at once: `f(w, psi_a, psi_b)`.
pub(super) fn for_each_pair_prediction<S: Sensor, const N: usize, const D: usize>(
    sensor: &S,
    [a, b]: [&Vector2<f32>; 2],
    filter: &ParticleFilter<N, D>,
    [batch_a, batch_b]: [&mut [f32]; 2],
    mut f: impl FnMut(f32, f32, f32),
) {
    let (states, weights) = (filter.states(), filter.weights());
    let size = batch_a.len().min(batch_b.len());
    if size == 0 {
        for (s, &w) in states.iter().zip(weights) {
            if w > 0.0 {
                f(w, sensor.predict_for_mi(a, s), sensor.predict_for_mi(b, s));
            }
        }
        return;
    }
    for (states, weights) in states.chunks(size).zip(weights.chunks(size)) {
        sensor.predict_all_for_mi(a, states, batch_a);
        sensor.predict_all_for_mi(b, states, batch_b);
        for (&w, (&pa, &pb)) in weights.iter().zip(batch_a.iter().zip(batch_b.iter())) {
            if w > 0.0 {
                f(w, pa, pb);
            }
        }
    }
}
