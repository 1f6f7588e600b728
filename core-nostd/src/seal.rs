//! Authenticated frames: a team key, a replay window per sender, and the team's
//! configuration digest on every frame.
//!
//! MAVLink 2's message signing is the model: a 48-bit tag over the frame and a
//! 48-bit counter that only grows, checked per sender. Here the tag is
//! HMAC-SHA256 under the team's 32-byte key, truncated to its first 6 bytes.
//!
//! # Layout
//!
//! ```text
//! version | sender | digest (u32 LE) | counter (u48 LE) | message frame | tag (6 bytes)
//! ```
//!
//! - `version` is [`SEAL_VERSION`]; `sender` the vehicle id; `digest` the
//!   [`ConfigDigest`] of the team's configuration and mission id.
//! - `counter` grows by one with every frame a sender seals, over its whole
//!   life, restarts included: the first frame's counter comes from the caller's
//!   clock ([`Sealer::seal`]'s floor; MAVLink's is 10 us units of wall time), so
//!   a restarted sender that sealed fewer frames than clock units resumes above
//!   what it sent before. Dense counters let the window tell reordered frames
//!   from replays.
//! - `message frame` is [`Message::encode`]'s output.
//! - `tag` is HMAC-SHA256(key, every byte before it), first [`TAG_LEN`] bytes.
//!
//! # Receiving
//!
//! [`Opener::open`] checks, in this order: length and version, the tag (constant
//! time), then, on authenticated bytes only, the digest, the sender (not the
//! receiver itself, inside the team), the sender's replay window, and the message
//! (it decodes, and names the header's sender). The first failure is the
//! [`Reject`] reason. A frame is accepted only if every check passed, and only
//! then does its counter enter the window.
//!
//! The window holds the highest counter heard from each sender and which of the
//! [`WINDOW`] counters below it were heard. A counter above the highest is new; one
//! inside the window is new once; one below it is a replay. So frames reordered by
//! up to [`WINDOW`] places pass once, and duplicates never.
//!
//! Invariants: no panic on any input; a rejected frame changes nothing but the
//! rejection counts and, for an authenticated frame with another digest and a
//! counter above every one accepted from its sender, the mask of teammates whose
//! latest authenticated frame had another configuration
//! ([`Opener::mismatched`]; a teammate's next good frame clears its bit). A
//! replayed frame of an earlier flight carries older counters and sets no bit.

use crate::msg::{max_frame_len, Message, MsgError};
use core::fmt;
use hmac::{Hmac, Mac};
use sha2::{Digest, Sha256};

/// Version byte of the sealed layout.
pub const SEAL_VERSION: u8 = 1;
/// Bytes of the team key.
pub const KEY_LEN: usize = 32;
/// Bytes of the truncated tag.
pub const TAG_LEN: usize = 6;
/// Bytes before the message frame.
pub const HEADER_LEN: usize = 1 + 1 + 4 + 6;
/// The largest counter (48 bits).
pub const COUNTER_MAX: u64 = (1 << 48) - 1;
/// Counters below a sender's highest that its window still tells apart.
pub const WINDOW: u64 = 256;
/// 64-bit words of a window's bitmap.
const WORDS: usize = (WINDOW / 64) as usize;

/// Largest sealed frame for team capacity V.
pub const fn max_sealed_len(v: usize) -> usize {
    HEADER_LEN + max_frame_len(v) + TAG_LEN
}

type HmacSha256 = Hmac<Sha256>;

/// Why a team key was refused.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub enum KeyError {
    /// Not `2 * KEY_LEN` hex digits (the count found, whitespace around them
    /// ignored).
    Length(usize),
    /// A character that is not a hex digit.
    NotHex,
}

impl fmt::Display for KeyError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Self::Length(n) => write!(
                f,
                "a team key is {} hex digits ({KEY_LEN} bytes), this one has {n}",
                2 * KEY_LEN
            ),
            Self::NotHex => f.write_str("a team key holds hex digits only"),
        }
    }
}

impl core::error::Error for KeyError {}

/// The team's secret, keyed once: sealing and opening clone the keyed state.
#[derive(Clone)]
pub struct TeamKey(HmacSha256);

impl fmt::Debug for TeamKey {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str("TeamKey(..)")
    }
}

impl TeamKey {
    /// The key of these bytes.
    pub fn new(key: &[u8; KEY_LEN]) -> Self {
        // HMAC pads a key shorter than SHA-256's 64-byte block with zeros, so the
        // padded block is the same key, and taking it cannot fail.
        let mut block = [0u8; 64];
        block[..KEY_LEN].copy_from_slice(key);
        Self(<HmacSha256 as hmac::digest::KeyInit>::new(&block.into()))
    }

    /// The key written as `2 * KEY_LEN` hex digits (either case), with any
    /// whitespace around them (a key file's trailing newline).
    pub fn from_hex(text: &[u8]) -> Result<Self, KeyError> {
        let text = text.trim_ascii();
        if text.len() != 2 * KEY_LEN {
            return Err(KeyError::Length(text.len()));
        }
        let mut key = [0u8; KEY_LEN];
        for (byte, pair) in key.iter_mut().zip(text.chunks_exact(2)) {
            let hi = hex_digit(pair[0]).ok_or(KeyError::NotHex)?;
            let lo = hex_digit(pair[1]).ok_or(KeyError::NotHex)?;
            *byte = hi << 4 | lo;
        }
        Ok(Self::new(&key))
    }

    fn tag(&self, bytes: &[u8]) -> [u8; TAG_LEN] {
        let mut mac = self.0.clone();
        mac.update(bytes);
        let full = mac.finalize().into_bytes();
        let mut tag = [0u8; TAG_LEN];
        tag.copy_from_slice(&full[..TAG_LEN]);
        tag
    }

    fn verify(&self, bytes: &[u8], tag: &[u8]) -> bool {
        let mut mac = self.0.clone();
        mac.update(bytes);
        mac.verify_truncated_left(tag).is_ok()
    }
}

fn hex_digit(c: u8) -> Option<u8> {
    match c {
        b'0'..=b'9' => Some(c - b'0'),
        b'a'..=b'f' => Some(c - b'a' + 10),
        b'A'..=b'F' => Some(c - b'A' + 10),
        _ => None,
    }
}

/// The 32-bit digest of a team's configuration: the first four bytes of SHA-256
/// over whatever the caller feeds it (`cosearch-config` feeds the vehicle
/// parameters, team size, strategy and mission id), little-endian.
#[derive(Clone, Default)]
pub struct ConfigDigest(Sha256);

impl ConfigDigest {
    /// An empty digest.
    pub fn new() -> Self {
        Self(Sha256::new())
    }

    /// Feeds bytes.
    pub fn update(&mut self, bytes: &[u8]) {
        self.0.update(bytes);
    }

    /// The digest of everything fed.
    pub fn finish(self) -> u32 {
        let full = self.0.finalize();
        u32::from_le_bytes([full[0], full[1], full[2], full[3]])
    }
}

/// Why a frame was not sealed.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub enum SealError {
    /// The message did not encode (the buffer is too small).
    Msg(MsgError),
    /// The sender's counter reached [`COUNTER_MAX`]: it may never seal again
    /// under this key.
    CounterExhausted,
}

impl fmt::Display for SealError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Self::Msg(e) => write!(f, "seal: {e}"),
            Self::CounterExhausted => f.write_str("seal: the frame counter is exhausted"),
        }
    }
}

impl core::error::Error for SealError {}

/// Seals one vehicle's frames.
#[derive(Debug, Clone)]
pub struct Sealer {
    key: TeamKey,
    sender: u8,
    digest: u32,
    last: Option<u64>,
}

impl Sealer {
    /// Frames of vehicle `sender` in the team of configuration `digest`.
    pub fn new(key: TeamKey, sender: u8, digest: u32) -> Self {
        Self {
            key,
            sender,
            digest,
            last: None,
        }
    }

    /// The counter of the last frame sealed.
    pub fn counter(&self) -> Option<u64> {
        self.last
    }

    /// Seals `msg` into `out` with the counter after the last one, or, for the
    /// first frame, `floor` (the caller's clock); returns the sealed frame. On
    /// `Err` nothing changed.
    pub fn seal<'b, const V: usize>(
        &mut self,
        msg: &Message<V>,
        floor: u64,
        out: &'b mut [u8],
    ) -> Result<&'b [u8], SealError> {
        let counter = match self.last {
            Some(last) => last.saturating_add(1),
            None => floor,
        };
        if counter > COUNTER_MAX {
            return Err(SealError::CounterExhausted);
        }
        let short = SealError::Msg(MsgError::BufferTooSmall);
        let (header, rest) = out.split_at_mut_checked(HEADER_LEN).ok_or(short)?;
        let len = msg.encode(rest).map_err(SealError::Msg)?.len();
        header[0] = SEAL_VERSION;
        header[1] = self.sender;
        header[2..6].copy_from_slice(&self.digest.to_le_bytes());
        header[6..12].copy_from_slice(&counter.to_le_bytes()[..6]);
        let body = HEADER_LEN + len;
        // Checked so the optimizer sees no slice past the end (panic-never).
        let end = body.checked_add(TAG_LEN).ok_or(short)?;
        let sealed = out.get_mut(..end).ok_or(short)?;
        let (signed, slot) = sealed.split_at_mut_checked(body).ok_or(short)?;
        let tag = self.key.tag(signed);
        for (to, from) in slot.iter_mut().zip(tag.iter()) {
            *to = *from;
        }
        self.last = Some(counter);
        Ok(sealed)
    }
}

/// Why a received frame was not taken. The first six come from [`Opener::open`];
/// the receiver raises the last two after opening.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub enum Reject {
    /// Too short, another seal version, or (authenticated) not a message of
    /// the sender named in the header.
    Malformed,
    /// The tag does not match: not sealed with the team key, or altered.
    Tag,
    /// Authenticated, but sealed for another configuration or mission.
    Config,
    /// The receiver's own id.
    OwnId,
    /// A sender outside the team.
    UnknownSender,
    /// A counter already heard, or too old to tell.
    Replay,
    /// A time step the receiver cannot take (too far ahead, or past and not a
    /// measurement).
    Step,
    /// A sender's measurement of a step already fused.
    Duplicate,
}

impl Reject {
    /// Every reason, in the order of [`Rejections`].
    pub const ALL: [Reject; 8] = [
        Self::Malformed,
        Self::Tag,
        Self::Config,
        Self::OwnId,
        Self::UnknownSender,
        Self::Replay,
        Self::Step,
        Self::Duplicate,
    ];

    /// The reason's name in reports (`summary.json`'s `rejected_frames` keys).
    pub fn name(self) -> &'static str {
        match self {
            Self::Malformed => "malformed",
            Self::Tag => "bad_tag",
            Self::Config => "wrong_config",
            Self::OwnId => "own_id",
            Self::UnknownSender => "unknown_sender",
            Self::Replay => "replay",
            Self::Step => "implausible_step",
            Self::Duplicate => "duplicate",
        }
    }

    fn index(self) -> usize {
        self as usize
    }
}

impl fmt::Display for Reject {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

/// Rejected frames counted per reason (saturating).
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub struct Rejections([u32; 8]);

impl Rejections {
    /// Counts one rejection.
    pub fn record(&mut self, why: Reject) {
        let n = &mut self.0[why.index()];
        *n = n.saturating_add(1);
    }

    /// Rejections for this reason.
    pub fn get(&self, why: Reject) -> u32 {
        self.0[why.index()]
    }

    /// Rejections for every reason.
    pub fn total(&self) -> u32 {
        self.0.iter().fold(0u32, |a, &n| a.saturating_add(n))
    }

    /// Adds another count into this one.
    pub fn add(&mut self, other: &Rejections) {
        for (a, b) in self.0.iter_mut().zip(other.0) {
            *a = a.saturating_add(b);
        }
    }

    /// (reason, count) for every reason.
    pub fn iter(&self) -> impl Iterator<Item = (Reject, u32)> + '_ {
        Reject::ALL.into_iter().map(|r| (r, self.get(r)))
    }
}

/// One sender's replay window.
#[derive(Debug, Clone, Copy, Default)]
struct Window {
    /// The highest counter accepted, if any.
    highest: Option<u64>,
    /// Bit d (word d / 64, bit d % 64): counter `highest - d` accepted.
    seen: [u64; WORDS],
}

impl Window {
    fn bit(&self, d: u64) -> bool {
        let (w, b) = ((d / 64) as usize, d % 64);
        self.seen.get(w).is_some_and(|x| x >> b & 1 == 1)
    }

    fn set(&mut self, d: u64) {
        let (w, b) = ((d / 64) as usize, d % 64);
        if let Some(x) = self.seen.get_mut(w) {
            *x |= 1 << b;
        }
    }

    /// Moves every bit `by` places up (older), dropping those past the window.
    fn age(&mut self, by: u64) {
        if by >= WINDOW {
            self.seen = [0; WORDS];
            return;
        }
        let (words, bits) = ((by / 64) as usize, by % 64);
        let old = self.seen;
        let at = |k: Option<usize>| k.and_then(|k| old.get(k).copied()).unwrap_or(0);
        for (i, x) in self.seen.iter_mut().enumerate() {
            let lo = at(i.checked_sub(words));
            let below = at(i.checked_sub(words + 1));
            *x = if bits == 0 {
                lo
            } else {
                lo << bits | below >> (64 - bits)
            };
        }
    }

    fn is_new(&self, c: u64) -> bool {
        match self.highest {
            None => true,
            Some(h) if c > h => true,
            Some(h) => h - c < WINDOW && !self.bit(h - c),
        }
    }

    fn accept(&mut self, c: u64) {
        match self.highest {
            Some(h) if c <= h => self.set(h - c),
            Some(h) => {
                self.age(c - h);
                self.set(0);
                self.highest = Some(c);
            }
            None => {
                self.seen = [0; WORDS];
                self.set(0);
                self.highest = Some(c);
            }
        }
    }
}

/// Opens the frames one vehicle receives, for a team of up to V.
#[derive(Debug, Clone)]
pub struct Opener<const V: usize> {
    key: TeamKey,
    own: u8,
    team: usize,
    digest: u32,
    windows: [Window; V],
    rejected: Rejections,
    mismatched: u32,
}

impl<const V: usize> Opener<V> {
    /// Frames for vehicle `own` of a team of `team` (at most V) with
    /// configuration `digest`.
    pub fn new(key: TeamKey, own: u8, team: usize, digest: u32) -> Self {
        Self {
            key,
            own,
            team: team.min(V),
            digest,
            windows: [Window::default(); V],
            rejected: Rejections::default(),
            mismatched: 0,
        }
    }

    /// The rejections so far.
    pub fn rejected(&self) -> &Rejections {
        &self.rejected
    }

    /// Counts a rejection the receiver made after opening ([`Reject::Step`],
    /// [`Reject::Duplicate`]).
    pub fn record(&mut self, why: Reject) {
        self.rejected.record(why);
    }

    /// Bit i: teammate i's latest authenticated frame had another configuration
    /// and a counter above all accepted from it (its next good frame clears the
    /// bit).
    pub fn mismatched(&self) -> u32 {
        self.mismatched
    }

    /// Forgets every sender's window: for a receiver that restarted its mission
    /// under a new key or digest, never otherwise.
    pub fn reset(&mut self, digest: u32) {
        self.digest = digest;
        self.windows = [Window::default(); V];
        self.mismatched = 0;
    }

    /// Checks one sealed frame (module docs) and returns its message and
    /// counter; a rejection is counted and changes nothing else.
    pub fn open(&mut self, sealed: &[u8]) -> Result<(Message<V>, u64), Reject> {
        let out = self.check(sealed);
        if let Err(why) = out {
            self.rejected.record(why);
        }
        out
    }

    fn check(&mut self, sealed: &[u8]) -> Result<(Message<V>, u64), Reject> {
        if sealed.len() < HEADER_LEN + 1 + TAG_LEN || sealed[0] != SEAL_VERSION {
            return Err(Reject::Malformed);
        }
        let (body, tag) = sealed.split_at(sealed.len() - TAG_LEN);
        if !self.key.verify(body, tag) {
            return Err(Reject::Tag);
        }
        let sender = body[1];
        let digest = u32::from_le_bytes([body[2], body[3], body[4], body[5]]);
        let mut counter = [0u8; 8];
        counter[..6].copy_from_slice(&body[6..12]);
        let counter = u64::from_le_bytes(counter);
        let from = usize::from(sender);
        if sender == self.own {
            return Err(Reject::OwnId);
        }
        if from >= self.team {
            return Err(Reject::UnknownSender);
        }
        if digest != self.digest {
            // Only a frame newer than all its sender's accepted ones says what
            // the sender flies now: a replay of an earlier flight (another
            // digest, older counters, no key needed) must not ground us.
            let newer = self
                .windows
                .get(from)
                .is_some_and(|w| w.highest.is_none_or(|h| counter > h));
            if newer {
                self.mismatched |= 1 << from.min(31);
            }
            return Err(Reject::Config);
        }
        let window = self.windows.get(from).ok_or(Reject::UnknownSender)?;
        if !window.is_new(counter) {
            return Err(Reject::Replay);
        }
        let msg = Message::<V>::decode(&body[HEADER_LEN..]).map_err(|_| Reject::Malformed)?;
        if msg.sender() != sender {
            return Err(Reject::Malformed);
        }
        self.windows[from].accept(counter);
        self.mismatched &= !(1 << from.min(31));
        Ok((msg, counter))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::msg::{Heartbeat, Measurement};

    const V: usize = 4;

    fn key(b: u8) -> TeamKey {
        TeamKey::new(&[b; KEY_LEN])
    }

    fn heartbeat(vehicle: u8, step: u32) -> Message<V> {
        Message::Heartbeat(Heartbeat { vehicle, step })
    }

    fn seal(s: &mut Sealer, m: &Message<V>, floor: u64) -> std::vec::Vec<u8> {
        let mut buf = [0u8; max_sealed_len(V)];
        s.seal(m, floor, &mut buf).unwrap().to_vec()
    }

    extern crate std;

    #[test]
    fn a_sealed_frame_opens_to_its_message_and_counter() {
        let mut s = Sealer::new(key(7), 1, 0xABCD);
        let mut o = Opener::<V>::new(key(7), 0, 3, 0xABCD);
        let m = Message::Measurement(Measurement {
            vehicle: 1,
            step: 4,
            position: [1.0, 2.0],
            velocity: [0.5, -0.5],
            z: 0.25,
        });
        let f = seal(&mut s, &m, 1000);
        assert_eq!(
            f.len(),
            HEADER_LEN + m.encode(&mut [0; 64]).unwrap().len() + TAG_LEN
        );
        assert_eq!(o.open(&f), Ok((m, 1000)));
        assert_eq!(o.rejected().total(), 0);
    }

    #[test]
    fn every_altered_byte_is_a_bad_tag_or_malformed_and_changes_nothing() {
        let mut s = Sealer::new(key(7), 1, 9);
        let f = seal(&mut s, &heartbeat(1, 3), 5);
        for i in 0..f.len() {
            for bit in 0..8 {
                let mut g = f.clone();
                g[i] ^= 1 << bit;
                let mut o = Opener::<V>::new(key(7), 0, 3, 9);
                let why = o.open(&g).unwrap_err();
                assert!(matches!(why, Reject::Tag | Reject::Malformed), "{i} {bit}");
                // The good frame still opens: the window did not move.
                assert!(o.open(&f).is_ok());
            }
        }
        let mut o = Opener::<V>::new(key(8), 0, 3, 9);
        assert_eq!(o.open(&f), Err(Reject::Tag));
        assert_eq!(o.open(&f[..f.len() - 1]), Err(Reject::Tag));
        assert_eq!(o.open(&[]), Err(Reject::Malformed));
        assert_eq!(o.rejected().get(Reject::Tag), 2);
    }

    #[test]
    fn replays_are_refused_and_reordering_within_the_window_passes_once() {
        let mut s = Sealer::new(key(1), 2, 0);
        let frames: std::vec::Vec<_> = (0..300)
            .map(|t| seal(&mut s, &heartbeat(2, t), 0))
            .collect();
        let mut o = Opener::<V>::new(key(1), 0, 4, 0);
        // The last first, then every earlier one inside the window (each once),
        // then the first one outside it.
        let last = frames.len() - 1;
        let oldest = last - (WINDOW as usize - 1);
        assert!(o.open(&frames[last]).is_ok());
        for t in (oldest..last).rev() {
            assert!(o.open(&frames[t]).is_ok(), "{t}");
            assert_eq!(o.open(&frames[t]), Err(Reject::Replay), "{t}");
        }
        assert_eq!(o.open(&frames[oldest - 1]), Err(Reject::Replay));
        assert_eq!(o.open(&frames[last]), Err(Reject::Replay));
        assert_eq!(o.rejected().get(Reject::Replay), WINDOW as u32 + 1);
        // In order, with gaps of every size up to past the window: each once.
        let mut o = Opener::<V>::new(key(1), 0, 4, 0);
        let mut t = 0;
        for gap in [1, 2, 63, 64, 65, 127, 128, 129, 255, 256, 257] {
            if t + gap >= frames.len() {
                break;
            }
            assert!(o.open(&frames[t]).is_ok(), "{t}");
            assert!(o.open(&frames[t + gap]).is_ok(), "{t} + {gap}");
            assert_eq!(o.open(&frames[t]), Err(Reject::Replay), "{t} after {gap}");
            t += gap + 1;
        }
    }

    #[test]
    fn counters_start_at_the_floor_and_a_restart_resumes_above() {
        let mut s = Sealer::new(key(1), 1, 0);
        seal(&mut s, &heartbeat(1, 0), 10);
        seal(&mut s, &heartbeat(1, 0), 3);
        seal(&mut s, &heartbeat(1, 0), 500);
        assert_eq!(s.counter(), Some(12), "dense after the first frame");
        let mut o = Opener::<V>::new(key(1), 0, 2, 0);
        let before = seal(&mut s, &heartbeat(1, 0), 50);
        assert!(o.open(&before).is_ok());
        // The restarted sender starts from its clock again, above what it sent.
        let mut again = Sealer::new(key(1), 1, 0);
        assert!(o.open(&seal(&mut again, &heartbeat(1, 0), 60)).is_ok());
        assert_eq!(o.open(&before), Err(Reject::Replay));
        let mut end = Sealer::new(key(1), 1, 0);
        let mut buf = [0u8; max_sealed_len(V)];
        assert!(end.seal(&heartbeat(1, 0), COUNTER_MAX, &mut buf).is_ok());
        assert_eq!(
            end.seal(&heartbeat(1, 0), 0, &mut buf),
            Err(SealError::CounterExhausted)
        );
        assert_eq!(end.counter(), Some(COUNTER_MAX));
    }

    #[test]
    fn other_configurations_own_and_unknown_senders_are_refused() {
        let mut o = Opener::<V>::new(key(1), 0, 3, 42);
        let other = seal(&mut Sealer::new(key(1), 2, 41), &heartbeat(2, 0), 0);
        assert_eq!(o.open(&other), Err(Reject::Config));
        assert_eq!(o.mismatched(), 0b100);
        // Its next frame of the team's configuration clears the bit.
        let good = seal(&mut Sealer::new(key(1), 2, 42), &heartbeat(2, 0), 5);
        assert!(o.open(&good).is_ok());
        assert_eq!(o.mismatched(), 0);
        // A replay of an earlier flight's frame (older counter) sets no bit;
        // a newer frame of another configuration does.
        assert_eq!(o.open(&other), Err(Reject::Config));
        assert_eq!(o.mismatched(), 0);
        let newer = seal(&mut Sealer::new(key(1), 2, 41), &heartbeat(2, 1), 9);
        assert_eq!(o.open(&newer), Err(Reject::Config));
        assert_eq!(o.mismatched(), 0b100);
        let own = seal(&mut Sealer::new(key(1), 0, 42), &heartbeat(0, 0), 0);
        assert_eq!(o.open(&own), Err(Reject::OwnId));
        let far = seal(&mut Sealer::new(key(1), 3, 42), &heartbeat(3, 0), 0);
        assert_eq!(o.open(&far), Err(Reject::UnknownSender));
        // A header naming one sender around another's message.
        let lying = seal(&mut Sealer::new(key(1), 1, 42), &heartbeat(2, 0), 0);
        assert_eq!(o.open(&lying), Err(Reject::Malformed));
        let r = o.rejected();
        assert_eq!(
            (
                r.get(Reject::Config),
                r.get(Reject::OwnId),
                r.get(Reject::UnknownSender)
            ),
            (3, 1, 1)
        );
        assert_eq!(r.total(), 6);
    }

    #[test]
    fn keys_parse_from_hex_and_refuse_anything_else() {
        let hex = b"00112233445566778899aabbccddeeff00112233445566778899AABBCCDDEEFF\n";
        let k = TeamKey::from_hex(hex).unwrap();
        let mut bytes = [0u8; KEY_LEN];
        for i in 0..KEY_LEN {
            bytes[i] = [
                0x00, 0x11, 0x22, 0x33, 0x44, 0x55, 0x66, 0x77, 0x88, 0x99, 0xaa, 0xbb, 0xcc, 0xdd,
                0xee, 0xff,
            ][i % 16];
        }
        assert_eq!(k.tag(b"x"), TeamKey::new(&bytes).tag(b"x"));
        assert_eq!(TeamKey::from_hex(b"0011").unwrap_err(), KeyError::Length(4));
        assert_eq!(TeamKey::from_hex(b"").unwrap_err(), KeyError::Length(0));
        let mut bad = *b"00112233445566778899aabbccddeeff00112233445566778899aabbccddeeff";
        bad[5] = b'g';
        assert_eq!(TeamKey::from_hex(&bad).unwrap_err(), KeyError::NotHex);
    }

    #[test]
    fn a_team_key_is_the_hmac_key_of_its_bytes() {
        let bytes = [0x5au8; KEY_LEN];
        let direct = TeamKey(HmacSha256::new_from_slice(&bytes).unwrap());
        assert_eq!(TeamKey::new(&bytes).tag(b"frame"), direct.tag(b"frame"));
    }

    #[test]
    fn the_tag_is_hmac_sha256_truncated() {
        // RFC 4231 test case 2: key "Jefe", data "what do ya want for nothing?".
        let mac = HmacSha256::new_from_slice(b"Jefe").unwrap();
        let k = TeamKey(mac);
        assert_eq!(
            k.tag(b"what do ya want for nothing?"),
            [0x5b, 0xdc, 0xc1, 0x46, 0xbf, 0x60]
        );
    }
}
