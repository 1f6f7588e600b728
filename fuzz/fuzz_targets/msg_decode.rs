//! Fuzzes the wire decoder: `Message::<4>::decode` must never panic on any bytes,
//! and whatever it accepts must survive a round trip: re-encoding gives a frame no
//! longer than the input (equal unless the input used overlong varints, which the
//! decoder accepts) that decodes to the same message, bit for bit, and encodes back
//! to itself.

#![no_main]

use cosearch_core::msg::{max_frame_len, Message, MsgError};
use libfuzzer_sys::fuzz_target;

const V: usize = 4;

/// Every field as bits, so NaN payloads compare equal to themselves.
fn bits(m: &Message<V>) -> Vec<u32> {
    match m {
        Message::Measurement(m) => vec![
            0,
            u32::from(m.vehicle),
            m.step,
            m.position[0].to_bits(),
            m.position[1].to_bits(),
            m.velocity[0].to_bits(),
            m.velocity[1].to_bits(),
            m.z.to_bits(),
        ],
        Message::Heartbeat(h) => vec![1, u32::from(h.vehicle), h.step],
        Message::Proposal(w) => {
            let p = w.to_proposal().expect("a decoded proposal is well formed");
            let mut v = vec![
                2,
                u32::from(p.from),
                p.step,
                u32::from(p.round),
                p.beta.to_bits(),
                u32::from(p.done),
                u32::from(p.n),
            ];
            for i in 0..usize::from(p.n) {
                for x in [p.controls[i], p.reference[i]] {
                    v.extend([x[0].to_bits(), x[1].to_bits()]);
                }
            }
            v
        }
    }
}

fuzz_target!(|data: &[u8]| {
    let msg = match Message::<V>::decode(data) {
        Ok(m) => m,
        Err(e) => {
            assert_ne!(e, MsgError::BufferTooSmall, "not a decoder error");
            return;
        }
    };
    let mut buf = [0u8; max_frame_len(V)];
    let frame = msg.encode(&mut buf).expect("a decoded message re-encodes");
    assert!(
        frame.len() <= data.len(),
        "canonical encoding is the shortest"
    );
    let again = Message::<V>::decode(frame).expect("a re-encoded message decodes");
    assert_eq!(bits(&again), bits(&msg), "round trip changed the message");
    let mut buf2 = [0u8; max_frame_len(V)];
    assert_eq!(
        again.encode(&mut buf2).unwrap(),
        frame,
        "encoding is a function"
    );
});
