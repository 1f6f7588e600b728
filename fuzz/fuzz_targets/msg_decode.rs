//! Fuzzes the wire decoder: `Message::<4>::decode` must never panic on any bytes,
//! and whatever it accepts must survive a round trip: re-encoding gives a frame no
//! longer than the input (equal unless the input used overlong varints, which the
//! decoder accepts) that decodes to the same message, bit for bit, and encodes back
//! to itself.

#![no_main]

use cosearch_core::msg::{max_frame_len, Message, MsgError};
use cosearch_tests::message_bits as bits;
use libfuzzer_sys::fuzz_target;

const V: usize = 4;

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
