//! Fuzzes the firmware's link framing and the frame opener: bytes of any kind fed
//! one at a time to a `Deframer` must never panic; every frame it accepts (COBS
//! and CRC good) that fits a sent frame must survive a round trip through
//! `encode_frame`, and opening it
//! must never panic: it is rejected with a reason, or, were it a sealed frame of
//! the team, opens to a message that re-encodes.

#![no_main]

use cosearch_core::seal::{Opener, TeamKey};
use cosearch_firmware::link::{encode_frame, link_buffer_len, Deframer, LinkError, CRC_LEN};
use libfuzzer_sys::fuzz_target;

const V: usize = 4;
const BUF: usize = link_buffer_len(V);

fuzz_target!(|data: &[u8]| {
    let mut deframer = Deframer::<BUF>::new();
    let mut opener = Opener::<V>::new(TeamKey::new(&[1; 32]), 0, V, 0);
    for &b in data {
        let Some(Ok(frame)) = deframer.push(b) else {
            continue;
        };
        let frame = frame.to_vec();
        let mut wire = [0u8; BUF + 2];
        // The deframer takes frames whose COBS form fills its buffer; the sender
        // also needs room for the worst-case COBS overhead and the delimiters.
        let n = match encode_frame::<BUF>(&frame, &mut wire) {
            Ok(n) => n,
            Err(LinkError::TooLong) => {
                assert!(cobs::max_encoding_length(frame.len() + CRC_LEN) + 2 > BUF);
                continue;
            }
            Err(e) => panic!("an accepted frame does not re-encode: {e}"),
        };
        let mut again = Deframer::<BUF>::new();
        let mut got = None;
        for &c in &wire[..n] {
            if let Some(r) = again.push(c) {
                got = Some(r.expect("a frame we encoded deframes").to_vec());
            }
        }
        assert_eq!(got.as_deref(), Some(&frame[..]), "round trip changed the frame");
        if let Ok((msg, _)) = opener.open(&frame) {
            let mut m = [0u8; BUF];
            msg.encode(&mut m).expect("an opened message re-encodes");
        }
    }
});
