//! Properties of the wire format (`cosearch_core::msg`), for team capacities
//! V = 1, 4 and 8, over arbitrary field values (floats drawn from all 2^32 bit
//! patterns: NaNs with any payload, infinities, subnormals, -0; compared as bits):
//!
//! - every `Message` variant (measurement, heartbeat, proposal of any team size
//!   1..=V, done or not) encodes within `max_frame_len(V)`, decodes to the same bits,
//!   and re-encodes to the same bytes; a buffer one byte short gives `BufferTooSmall`;
//! - every proper prefix of a valid frame is `Truncated` (the empty one `Empty`);
//!   a valid frame followed by any bytes is `Oversized`; any first byte other than
//!   `WIRE_VERSION` is `Version(byte)`, whatever follows;
//! - out-of-range content is `Invalid`: a sender id >= V, a proposal from a vehicle
//!   outside its team;
//! - a frame of a team of n decodes under every capacity V >= n to the same message,
//!   and is rejected (never decoded) under a capacity V < n;
//! - `decode` never panics on arbitrary bytes or on random mutations of valid frames,
//!   only returns errors a decoder may return, and whatever it accepts re-encodes to
//!   a frame no longer than the input that decodes again to the same message.
//!
//! The decoder accepts overlong (non-canonical) varints, e.g. `[1, 2, 0, 0x80,
//! 0x00]` decodes to the same heartbeat as `[1, 2, 0, 0x00]`, and `[1, 0x82, 0x00,
//! 0, 0]` too (overlong enum tag), so a message has several valid frames; core's
//! `msg` docs say so, and `overlong_varints_decode_to_the_same_message` holds it.
//! It would matter only if frames were compared, hashed or authenticated as bytes.
//!
//! Plus the fuzz seed corpus (`fuzz/corpus/msg_decode/`) is generated here and
//! checked to be current: `COSEARCH_WRITE_CORPUS=1 cargo test -p cosearch-tests
//! --test msg_properties seed_corpus` rewrites it.

use cosearch_core::msg::{
    max_frame_len, Heartbeat, Measurement, Message, MsgError, Out, Query, Sighting, Sightings,
    WIRE_VERSION,
};
use cosearch_core::planner::Proposal;
use cosearch_core::vehicle::Kinematics;
use nalgebra::Vector2;
use proptest::prelude::*;
use proptest::test_runner::Config as ProptestConfig;
use std::path::PathBuf;

fn cases(n: u32) -> ProptestConfig {
    ProptestConfig {
        cases: n,
        // Keep regressions in the failure message, not in files of the source tree.
        failure_persistence: None,
        ..ProptestConfig::default()
    }
}

/// Any f32 bit pattern.
fn any_f32() -> impl Strategy<Value = f32> {
    any::<u32>().prop_map(f32::from_bits)
}

fn any_point() -> impl Strategy<Value = Vector2<f32>> {
    (any_f32(), any_f32()).prop_map(|(x, y)| Vector2::new(x, y))
}

/// A valid measurement of a team of capacity V.
fn measurement<const V: usize>() -> impl Strategy<Value = Message<V>> {
    (
        0..V as u8,
        any::<u32>(),
        [any_f32(), any_f32()],
        [any_f32(), any_f32()],
        any_f32(),
    )
        .prop_map(|(vehicle, step, position, velocity, z)| {
            Message::Measurement(Measurement {
                vehicle,
                step,
                position,
                velocity,
                z,
            })
        })
}

fn heartbeat<const V: usize>() -> impl Strategy<Value = Message<V>> {
    (0..V as u8, any::<u32>())
        .prop_map(|(vehicle, step)| Message::Heartbeat(Heartbeat { vehicle, step }))
}

fn query<const V: usize>() -> impl Strategy<Value = Message<V>> {
    (0..V as u8, any::<u32>(), any::<u32>(), any::<bool>()).prop_map(
        |(vehicle, step, about, standing_down)| {
            Message::Query(Query {
                vehicle,
                step,
                about,
                standing_down,
            })
        },
    )
}

fn out<const V: usize>() -> impl Strategy<Value = Message<V>> {
    (
        0..V as u8,
        any::<u32>(),
        [any_f32(), any_f32(), any_f32(), any_f32()],
        any::<bool>(),
    )
        .prop_map(|(vehicle, step, state, landing)| {
            Message::Out(Out {
                vehicle,
                step,
                state,
                landing,
            })
        })
}

/// Sightings of distinct teammates, in any order.
fn sightings<const V: usize>() -> impl Strategy<Value = Message<V>> {
    let seen = (
        any::<u32>(),
        [any_f32(), any_f32(), any_f32(), any_f32()],
        proptest::option::of(any::<u32>()),
        any::<bool>(),
    );
    (
        0..V as u8,
        any::<u32>(),
        Just((0..V as u8).collect::<Vec<u8>>()).prop_shuffle(),
        0..=V,
        proptest::collection::vec(seen, V),
    )
        .prop_map(|(vehicle, step, ids, k, xs)| {
            let seen = ids[..k]
                .iter()
                .zip(xs)
                .map(|(&about, (heard, state, flown_until, out))| Sighting {
                    about,
                    heard,
                    state,
                    flown_until,
                    out,
                })
                .collect();
            Message::Sightings(Sightings {
                vehicle,
                step,
                seen,
            })
        })
}

/// A proposal of a team of n in 1..=V, from any member.
fn proposal_of<const V: usize>() -> impl Strategy<Value = Proposal<V>> {
    sized_proposal::<V>(1..=V)
}

/// A proposal of a team of n in `sizes` (within 1..=V), from any member.
fn sized_proposal<const V: usize>(
    sizes: std::ops::RangeInclusive<usize>,
) -> impl Strategy<Value = Proposal<V>> {
    sizes.prop_flat_map(|n| {
        (
            0..n as u8,
            any::<u32>(),
            any::<u8>(),
            any_f32(),
            any::<bool>(),
            proptest::collection::vec(any_point(), n),
            proptest::collection::vec(any_point(), n),
            (any_point(), any_point()),
            any::<u32>(),
            any::<u32>(),
        )
            .prop_map(
                move |(from, step, round, beta, done, c, r, (p, v), stale, lost)| {
                    let mut controls = [Vector2::zeros(); V];
                    let mut reference = [Vector2::zeros(); V];
                    controls[..n].copy_from_slice(&c);
                    reference[..n].copy_from_slice(&r);
                    Proposal {
                        from,
                        step,
                        round,
                        beta,
                        done,
                        n: n as u8,
                        controls,
                        reference,
                        state: Kinematics {
                            position: p,
                            velocity: v,
                        },
                        stale,
                        lost,
                    }
                },
            )
    })
}

fn proposal<const V: usize>() -> impl Strategy<Value = Message<V>> {
    proposal_of::<V>().prop_map(|p| Message::Proposal((&p).into()))
}

fn message<const V: usize>() -> impl Strategy<Value = Message<V>> {
    prop_oneof![
        measurement::<V>(),
        heartbeat::<V>(),
        proposal::<V>(),
        query::<V>(),
        sightings::<V>(),
        out::<V>()
    ]
}

fn encode<const V: usize>(m: &Message<V>) -> Vec<u8> {
    let mut buf = vec![0u8; max_frame_len(V)];
    m.encode(&mut buf)
        .expect("every valid message fits max_frame_len")
        .to_vec()
}

/// The errors `decode` may return (never `BufferTooSmall`).
fn decode_error(e: MsgError) -> bool {
    matches!(
        e,
        MsgError::Empty
            | MsgError::Version(_)
            | MsgError::Truncated
            | MsgError::Oversized
            | MsgError::Malformed
            | MsgError::Invalid
    )
}

/// What any decode result must satisfy: a decoder error, or a message that
/// re-encodes to a frame no longer than `frame` (identical unless `frame` used
/// overlong varints, see `decoder_rejects_overlong_varints`) that decodes again to
/// the same message.
fn check_decode<const V: usize>(frame: &[u8]) -> Result<(), TestCaseError> {
    match Message::<V>::decode(frame) {
        Err(e) => {
            prop_assert!(decode_error(e), "{e:?}");
            if frame.is_empty() {
                prop_assert_eq!(e, MsgError::Empty);
            } else if frame[0] != WIRE_VERSION {
                prop_assert_eq!(e, MsgError::Version(frame[0]));
            }
        }
        Ok(m) => {
            let again = encode(&m);
            prop_assert!(again.len() <= frame.len());
            let back = Message::<V>::decode(&again).unwrap();
            prop_assert_eq!(
                cosearch_tests::message_bits(&back),
                cosearch_tests::message_bits(&m)
            );
            prop_assert_eq!(encode(&back), again);
        }
    }
    Ok(())
}

/// The round-trip and framing properties of one valid message.
fn check_valid<const V: usize>(
    m: &Message<V>,
    cut: prop::sample::Index,
    garbage: &[u8],
    version: u8,
) -> Result<(), TestCaseError> {
    let frame = encode(m);
    prop_assert!(frame.len() <= max_frame_len(V));
    prop_assert_eq!(frame[0], WIRE_VERSION);
    // Round trip, by bits, and canonical re-encoding.
    let back = Message::<V>::decode(&frame).unwrap();
    prop_assert_eq!(
        cosearch_tests::message_bits(&back),
        cosearch_tests::message_bits(m)
    );
    prop_assert_eq!(encode(&back), frame.clone());
    // One byte short of the frame: the encoder refuses.
    let mut short = vec![0u8; frame.len() - 1];
    prop_assert_eq!(m.encode(&mut short), Err(MsgError::BufferTooSmall));
    // Every proper prefix.
    prop_assert_eq!(Message::<V>::decode(&[]), Err(MsgError::Empty));
    for k in 1..frame.len() {
        prop_assert_eq!(
            Message::<V>::decode(&frame[..k]),
            Err(MsgError::Truncated),
            "prefix of {} of {} bytes",
            k,
            frame.len()
        );
    }
    let k = 1 + cut.index(frame.len() - 1);
    prop_assert_eq!(Message::<V>::decode(&frame[..k]), Err(MsgError::Truncated));
    // Appended bytes.
    let mut long = frame.clone();
    long.extend_from_slice(garbage);
    prop_assert_eq!(Message::<V>::decode(&long), Err(MsgError::Oversized));
    // Another version byte, with the body or with nothing.
    let mut other = frame.clone();
    other[0] = version;
    prop_assert_eq!(
        Message::<V>::decode(&other),
        Err(MsgError::Version(version))
    );
    prop_assert_eq!(
        Message::<V>::decode(&[version]),
        Err(MsgError::Version(version))
    );
    Ok(())
}

fn other_version() -> impl Strategy<Value = u8> {
    any::<u8>().prop_filter("not the wire version", |v| *v != WIRE_VERSION)
}

fn garbage() -> impl Strategy<Value = Vec<u8>> {
    proptest::collection::vec(any::<u8>(), 1..64)
}

proptest! {
    #![proptest_config(cases(1000))]

    #[test]
    fn every_message_round_trips_and_frames_strictly_v4(
        m in message::<4>(),
        cut in any::<prop::sample::Index>(),
        g in garbage(),
        v in other_version(),
    ) {
        check_valid(&m, cut, &g, v)?;
    }

    #[test]
    fn every_message_round_trips_and_frames_strictly_v1(
        m in message::<1>(),
        cut in any::<prop::sample::Index>(),
        g in garbage(),
        v in other_version(),
    ) {
        check_valid(&m, cut, &g, v)?;
    }

    #[test]
    fn every_message_round_trips_and_frames_strictly_v8(
        m in message::<8>(),
        cut in any::<prop::sample::Index>(),
        g in garbage(),
        v in other_version(),
    ) {
        check_valid(&m, cut, &g, v)?;
    }

    #[test]
    fn proposals_of_every_team_size_round_trip(p in proposal_of::<4>()) {
        let m = Message::<4>::Proposal((&p).into());
        let Message::Proposal(w) = Message::<4>::decode(&encode(&m)).unwrap() else {
            panic!("a proposal decodes to a proposal");
        };
        let q = Proposal::from_wire(&w).unwrap();
        prop_assert_eq!(
            (q.from, q.step, q.round, q.done, q.n),
            (p.from, p.step, p.round, p.done, p.n)
        );
        prop_assert_eq!(q.beta.to_bits(), p.beta.to_bits());
        for i in 0..usize::from(p.n) {
            for a in 0..2 {
                prop_assert_eq!(q.controls[i][a].to_bits(), p.controls[i][a].to_bits());
                prop_assert_eq!(q.reference[i][a].to_bits(), p.reference[i][a].to_bits());
            }
        }
    }

    #[test]
    fn out_of_range_senders_are_invalid(
        vehicle in 4u8.., step in any::<u32>(), z in any_f32(), p in proposal_of::<4>(),
        from_offset in 0u8..=251,
    ) {
        let frames = [
            encode(&Message::<4>::Heartbeat(Heartbeat { vehicle, step })),
            encode(&Message::<4>::Measurement(Measurement {
                vehicle, step, position: [1.0, 2.0], velocity: [0.0, 0.0], z,
            })),
            // A proposal from a vehicle outside its own team of n.
            encode(&Message::<4>::Proposal(
                (&Proposal { from: p.n + from_offset.min(255 - p.n), ..p }).into(),
            )),
        ];
        for f in &frames {
            prop_assert_eq!(Message::<4>::decode(f), Err(MsgError::Invalid));
        }
    }

    #[test]
    fn frames_decode_under_every_capacity_that_holds_the_team(m in message::<2>()) {
        let frame = encode(&m);
        prop_assert_eq!(cosearch_tests::message_bits(&Message::<2>::decode(&frame).unwrap()), cosearch_tests::message_bits(&m));
        prop_assert_eq!(cosearch_tests::message_bits(&Message::<4>::decode(&frame).unwrap()), cosearch_tests::message_bits(&m));
        prop_assert_eq!(cosearch_tests::message_bits(&Message::<8>::decode(&frame).unwrap()), cosearch_tests::message_bits(&m));
        prop_assert_eq!(cosearch_tests::message_bits(&Message::<32>::decode(&frame).unwrap()), cosearch_tests::message_bits(&m));
    }

    #[test]
    fn frames_of_a_larger_team_are_rejected(p in sized_proposal::<8>(5..=8)) {
        let frame = encode(&Message::<8>::Proposal((&p).into()));
        let r = Message::<4>::decode(&frame);
        prop_assert!(matches!(r, Err(e) if decode_error(e)), "{:?}", r);
    }

}

proptest! {
    #![proptest_config(cases(4000))]

    #[test]
    fn decode_is_total_on_arbitrary_bytes(bytes in proptest::collection::vec(any::<u8>(), 0..200)) {
        check_decode::<4>(&bytes)?;
        check_decode::<1>(&bytes)?;
        check_decode::<8>(&bytes)?;
        // With the right version byte, so the body reaches postcard.
        let mut versioned = bytes.clone();
        versioned.insert(0, WIRE_VERSION);
        check_decode::<4>(&versioned)?;
    }

    #[test]
    fn decode_is_total_on_mutated_frames(
        m in message::<4>(),
        edits in proptest::collection::vec((any::<prop::sample::Index>(), any::<u8>()), 1..4),
    ) {
        let mut frame = encode(&m);
        for (at, byte) in edits {
            let i = at.index(frame.len());
            frame[i] = byte;
        }
        check_decode::<4>(&frame)?;
    }
}

#[test]
fn overlong_varints_decode_to_the_same_message() {
    let canonical = Message::<4>::decode(&[WIRE_VERSION, 2, 0, 0x00]).unwrap();
    for frame in [
        &[WIRE_VERSION, 2, 0, 0x80, 0x00][..],
        &[WIRE_VERSION, 2, 0, 0x80, 0x80, 0x80, 0x80, 0x00],
        &[WIRE_VERSION, 0x82, 0x00, 0, 0],
    ] {
        assert_eq!(
            Message::<4>::decode(frame),
            Ok(canonical.clone()),
            "{frame:?}"
        );
    }
}

// ---------------------------------------------------------------------------
// The fuzz seed corpus

fn corpus_dir() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../fuzz/corpus/msg_decode")
}

fn team_proposal(n: u8, from: u8, round: u8, done: bool) -> Message<4> {
    let mut controls = [Vector2::zeros(); 4];
    let mut reference = [Vector2::zeros(); 4];
    for i in 0..usize::from(n) {
        controls[i] = Vector2::new(0.25 * i as f32 - 0.5, 1.0 - 0.5 * i as f32);
        reference[i] = Vector2::new(-0.125, 0.0625 * i as f32);
    }
    Message::Proposal(
        (&Proposal {
            from,
            step: 7,
            round,
            beta: 0.5f32.powi(i32::from(round)),
            done,
            n,
            controls,
            reference,
            state: Kinematics {
                position: Vector2::new(9.0, 5.0),
                velocity: Vector2::new(1.0, -0.5),
            },
            stale: 0,
            lost: 0,
        })
            .into(),
    )
}

/// The seed corpus: name -> bytes. `valid-*` decode, `bad-*` do not.
fn seeds() -> Vec<(&'static str, Vec<u8>)> {
    let measurement = |z: f32, step: u32| {
        Message::<4>::Measurement(Measurement {
            vehicle: 1,
            step,
            position: [9.0, 5.0],
            velocity: [-1.0, 0.5],
            z,
        })
    };
    let four = encode(&team_proposal(4, 2, 3, false));
    let mut garbage = four.clone();
    garbage.extend_from_slice(&[0, 0xff]);
    let mut wrong_version = four.clone();
    wrong_version[0] = WIRE_VERSION + 1;
    let mut bad_tag = encode(&Message::<4>::Heartbeat(Heartbeat {
        vehicle: 0,
        step: 0,
    }));
    // One past the last variant (Out).
    bad_tag[1] = 6;
    let sighting = |about| Sighting {
        about,
        heard: 7,
        state: [12.0, 30.5, -1.0, 0.25],
        flown_until: Some(8),
        out: false,
    };
    let sightings_of = |ids: &[u8]| {
        Message::<4>::Sightings(Sightings {
            vehicle: 2,
            step: 9,
            seen: ids.iter().map(|&i| sighting(i)).collect(),
        })
    };
    vec![
        ("valid-measurement", encode(&measurement(0.75, 3))),
        (
            "valid-measurement-nan",
            encode(&measurement(f32::NAN, u32::MAX)),
        ),
        (
            "valid-heartbeat",
            encode(&Message::<4>::Heartbeat(Heartbeat {
                vehicle: 3,
                step: 1_000_000,
            })),
        ),
        ("valid-proposal-n1", encode(&team_proposal(1, 0, 0, false))),
        ("valid-proposal-n2", encode(&team_proposal(2, 1, 1, false))),
        ("valid-proposal-n4", four.clone()),
        (
            "valid-proposal-n4-done",
            encode(&team_proposal(4, 0, 10, true)),
        ),
        (
            "valid-query",
            encode(&Message::<4>::Query(Query {
                vehicle: 0,
                step: 9,
                about: 0b1010,
                standing_down: true,
            })),
        ),
        ("valid-sightings", encode(&sightings_of(&[3, 0, 1]))),
        (
            "valid-out",
            encode(&Message::<4>::Out(Out {
                vehicle: 3,
                step: 12,
                state: [40.5, 2.25, -0.5, 1.0],
                landing: false,
            })),
        ),
        ("bad-sightings-repeated", encode(&sightings_of(&[1, 1]))),
        ("bad-sightings-outside", encode(&sightings_of(&[4]))),
        ("bad-empty", Vec::new()),
        ("bad-version", wrong_version),
        ("bad-truncated", four[..four.len() / 2].to_vec()),
        ("bad-trailing-garbage", garbage),
        ("bad-tag", bad_tag),
        (
            "bad-sender",
            encode(&Message::<4>::Heartbeat(Heartbeat {
                vehicle: 4,
                step: 0,
            })),
        ),
        // A u32 varint of 6 bytes.
        (
            "bad-varint-too-long",
            vec![WIRE_VERSION, 2, 0, 0xff, 0xff, 0xff, 0xff, 0xff, 0x0f],
        ),
        // Accepted today (see `decoder_rejects_overlong_varints`): the heartbeat
        // {vehicle 0, step 0} with its step written in two bytes.
        (
            "valid-overlong-varint",
            vec![WIRE_VERSION, 2, 0, 0x80, 0x00],
        ),
    ]
}

#[test]
fn seed_corpus_is_current() {
    let dir = corpus_dir();
    let write = std::env::var_os("COSEARCH_WRITE_CORPUS").is_some();
    if write {
        std::fs::create_dir_all(&dir).unwrap();
    }
    for (name, bytes) in seeds() {
        let decoded = Message::<4>::decode(&bytes);
        assert_eq!(
            decoded.is_ok(),
            name.starts_with("valid-"),
            "{name}: {decoded:?}"
        );
        let path = dir.join(name);
        if write {
            std::fs::write(&path, &bytes).unwrap();
        } else {
            let on_disk = std::fs::read(&path).unwrap_or_else(|e| {
                panic!(
                    "{}: {e}; regenerate with COSEARCH_WRITE_CORPUS=1",
                    path.display()
                )
            });
            assert_eq!(
                on_disk, bytes,
                "{name} is stale; regenerate with COSEARCH_WRITE_CORPUS=1"
            );
        }
    }
}
