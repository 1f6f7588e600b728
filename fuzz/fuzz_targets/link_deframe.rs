//! Fuzzes the firmware's link framing: bytes of any kind fed one at a time to a
//! `Deframer` must never panic, and every frame it accepts (COBS and CRC good)
//! whose message decodes must survive a round trip: `encode_frame` of that message
//! deframes to the same message bytes.

#![no_main]

use cosearch_core::msg::Message;
use cosearch_firmware::link::{encode_frame, link_buffer_len, Deframer};
use libfuzzer_sys::fuzz_target;

const V: usize = 4;
const BUF: usize = link_buffer_len(V);

fuzz_target!(|data: &[u8]| {
    let mut deframer = Deframer::<BUF>::new();
    for &b in data {
        let Some(Ok(frame)) = deframer.push(b) else {
            continue;
        };
        let Ok(msg) = Message::<V>::decode(frame) else {
            continue;
        };
        let mut wire = [0u8; BUF + 2];
        let n = encode_frame::<V, BUF>(&msg, &mut wire).expect("a decoded message re-encodes");
        let mut again = Deframer::<BUF>::new();
        let mut got = None;
        for &c in &wire[..n] {
            if let Some(r) = again.push(c) {
                got = Some(r.expect("a frame we encoded deframes").to_vec());
            }
        }
        let got = got.expect("the encoded frame closes");
        let back = Message::<V>::decode(&got).expect("our frame decodes");
        let mut m1 = [0u8; BUF];
        let mut m2 = [0u8; BUF];
        assert_eq!(
            msg.encode(&mut m1).expect("encodes"),
            back.encode(&mut m2).expect("encodes"),
            "round trip changed the message"
        );
    }
});
