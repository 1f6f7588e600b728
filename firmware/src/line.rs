//! NMEA-style ASCII sentences, the framing of the bearing sensor and setpoint lines.
//!
//! A sentence is `$<body>*<hh>\r\n`: a `$`, a body of printable ASCII without `$`,
//! `*`, CR or LF, a `*`, the XOR of every body byte as two hex digits (written upper
//! case, read in either case), and CR LF (a bare LF is accepted on input). The body
//! is comma-separated fields, the first naming the sentence. This is NMEA 0183's
//! framing (`$GPGLL,5057.970,N,00146.110,E,142451,A*27`), with our own sentences.
//!
//! Invariants: [`LineBuffer`] holds at most `L` bytes and never allocates; a line
//! longer than that is reported once ([`LineError::TooLong`]) and skipped up to
//! its LF; a `$` always starts a new sentence (bytes before it are dropped), so the
//! reader resynchronizes after garbage. Parsing is total: every input gets a value
//! or a [`LineError`], never a panic.

use core::fmt::{self, Write as _};

/// Longest sentence a [`LineBuffer`] for the sensor and setpoint lines holds,
/// `$` to checksum, without CR LF (NMEA's 82 bytes less the CR LF).
pub const LINE_MAX: usize = 80;

/// Why a line is not a sentence.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub enum LineError {
    /// Longer than the buffer; skipped up to its LF.
    TooLong,
    /// No `$`, no `*hh`, bad hex, or not ASCII.
    Malformed,
    /// The checksum does not match the body.
    Checksum,
}

impl fmt::Display for LineError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(match self {
            Self::TooLong => "line longer than the buffer",
            Self::Malformed => "line is not a $...*hh sentence",
            Self::Checksum => "sentence checksum mismatch",
        })
    }
}

impl core::error::Error for LineError {}

/// XOR of `body`, the sentence checksum.
pub fn checksum(body: &[u8]) -> u8 {
    body.iter().fold(0, |a, b| a ^ b)
}

/// What one byte did to a [`LineBuffer`].
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Feed {
    /// The line goes on (or the byte was dropped as junk between lines).
    Pending,
    /// A line ended; [`LineBuffer::line`] holds it until the next byte.
    Line,
    /// A line ended that did not fit.
    Error(LineError),
}

/// Bounded assembler of LF-terminated lines, fed one byte at a time.
#[derive(Debug, Clone)]
pub struct LineBuffer<const L: usize> {
    buf: heapless::Vec<u8, L>,
    overflow: bool,
    complete: bool,
}

impl<const L: usize> Default for LineBuffer<L> {
    fn default() -> Self {
        Self::new()
    }
}

impl<const L: usize> LineBuffer<L> {
    /// An empty buffer.
    pub const fn new() -> Self {
        Self {
            buf: heapless::Vec::new(),
            overflow: false,
            complete: false,
        }
    }

    /// Feeds one byte.
    pub fn push(&mut self, b: u8) -> Feed {
        if self.complete {
            self.buf.clear();
            self.complete = false;
        }
        match b {
            b'\n' => {
                if core::mem::take(&mut self.overflow) {
                    self.buf.clear();
                    return Feed::Error(LineError::TooLong);
                }
                if self.buf.last() == Some(&b'\r') {
                    self.buf.pop();
                }
                if self.buf.is_empty() {
                    Feed::Pending
                } else {
                    self.complete = true;
                    Feed::Line
                }
            }
            b'$' => {
                self.buf.clear();
                self.overflow = false;
                // Fits: L >= 1 is needed for any line; with L == 0 it overflows.
                if self.buf.push(b).is_err() {
                    self.overflow = true;
                }
                Feed::Pending
            }
            _ => {
                if !self.overflow && self.buf.push(b).is_err() {
                    self.overflow = true;
                    self.buf.clear();
                }
                Feed::Pending
            }
        }
    }

    /// The line that just ended (after [`Feed::Line`]), without CR LF.
    pub fn line(&self) -> &[u8] {
        if self.complete {
            &self.buf
        } else {
            &[]
        }
    }

    /// Drops a partial line.
    pub fn clear(&mut self) {
        self.buf.clear();
        self.overflow = false;
        self.complete = false;
    }
}

fn hex_digit(b: u8) -> Option<u8> {
    match b {
        b'0'..=b'9' => Some(b - b'0'),
        b'a'..=b'f' => Some(b - b'a' + 10),
        b'A'..=b'F' => Some(b - b'A' + 10),
        _ => None,
    }
}

/// Checks `$body*hh` (no CR LF) and returns the body.
pub fn verify(line: &[u8]) -> Result<&[u8], LineError> {
    let rest = line.strip_prefix(b"$").ok_or(LineError::Malformed)?;
    let star = rest
        .iter()
        .rposition(|&b| b == b'*')
        .ok_or(LineError::Malformed)?;
    let body = rest.get(..star).ok_or(LineError::Malformed)?;
    let hex = rest.get(star + 1..).ok_or(LineError::Malformed)?;
    let [hi, lo] = hex else {
        return Err(LineError::Malformed);
    };
    let want = hex_digit(*hi)
        .zip(hex_digit(*lo))
        .map(|(h, l)| (h << 4) | l)
        .ok_or(LineError::Malformed)?;
    let printable = body
        .iter()
        .all(|&b| (0x20..0x7f).contains(&b) && b != b'$' && b != b'*');
    if !printable {
        return Err(LineError::Malformed);
    }
    if checksum(body) != want {
        return Err(LineError::Checksum);
    }
    Ok(body)
}

/// The comma-separated fields of a verified body, each as UTF-8 (ASCII) text;
/// `None` if there are not exactly `K` fields.
pub fn fields<const K: usize>(body: &[u8]) -> Option<[&str; K]> {
    let mut out = [""; K];
    let mut parts = body.split(|&b| b == b',');
    for slot in out.iter_mut() {
        *slot = core::str::from_utf8(parts.next()?).ok()?;
    }
    if parts.next().is_some() {
        return None;
    }
    Some(out)
}

/// Writes the sentence `$<body>*hh\r\n` into `out` (cleared first). The body must
/// not contain `$`, `*`, CR or LF; `Err` if it does or `out` is too small.
pub fn sentence<const C: usize>(
    out: &mut heapless::String<C>,
    body: fmt::Arguments<'_>,
) -> Result<(), fmt::Error> {
    out.clear();
    out.write_char('$')?;
    out.write_fmt(body)?;
    let b = out.as_bytes().get(1..).unwrap_or(&[]);
    if b.iter().any(|&c| matches!(c, b'$' | b'*' | b'\r' | b'\n')) {
        return Err(fmt::Error);
    }
    let sum = checksum(b);
    write!(out, "*{sum:02X}\r\n")
}

#[cfg(test)]
mod tests {
    use super::*;

    fn feed<const L: usize>(
        lb: &mut LineBuffer<L>,
        bytes: &[u8],
    ) -> Vec<Result<Vec<u8>, LineError>> {
        let mut out = Vec::new();
        for &b in bytes {
            match lb.push(b) {
                Feed::Pending => {}
                Feed::Line => out.push(Ok(lb.line().to_vec())),
                Feed::Error(e) => out.push(Err(e)),
            }
        }
        out
    }

    #[test]
    fn nmea_checksum_matches_a_real_sentence() {
        let line = b"$GPGLL,5057.970,N,00146.110,E,142451,A*27";
        assert_eq!(verify(line).unwrap(), &line[1..line.len() - 3]);
        let mut s = heapless::String::<LINE_MAX>::new();
        sentence(
            &mut s,
            format_args!("GPGLL,5057.970,N,00146.110,E,142451,A"),
        )
        .unwrap();
        assert_eq!(s.as_str(), "$GPGLL,5057.970,N,00146.110,E,142451,A*27\r\n");
    }

    #[test]
    fn verify_rejects_bad_sentences() {
        assert_eq!(verify(b"$BRQ,1*5C"), Ok(&b"BRQ,1"[..]));
        assert_eq!(verify(b"$brq,1*5c"), Err(LineError::Checksum));
        assert_eq!(verify(b"$BRQ,1*5c"), Ok(&b"BRQ,1"[..]));
        assert_eq!(verify(b"$BRQ,1*5D"), Err(LineError::Checksum));
        for bad in [
            &b""[..],
            b"BRQ,1*5C",
            b"$BRQ,1",
            b"$BRQ,1*5",
            b"$BRQ,1*5CC",
            b"$BRQ,1*G0",
            b"$BR\xffQ*00",
            b"$*",
        ] {
            assert_eq!(verify(bad), Err(LineError::Malformed), "{bad:?}");
        }
        assert_eq!(fields::<2>(b"BRQ,1"), Some(["BRQ", "1"]));
        assert_eq!(fields::<2>(b"BRQ"), None);
        assert_eq!(fields::<2>(b"BRQ,1,2"), None);
    }

    #[test]
    fn line_buffer_is_bounded_and_resynchronizes() {
        let mut lb = LineBuffer::<8>::new();
        let got = feed(&mut lb, b"$A*00\r\n\r\n$0123456789\njunk$B*00\n\n");
        assert_eq!(
            got,
            vec![
                Ok(b"$A*00".to_vec()),
                Err(LineError::TooLong),
                Ok(b"$B*00".to_vec())
            ]
        );
        // A `$` inside an overlong line starts afresh.
        let got = feed(&mut lb, b"$0123456789$C*00\n");
        assert_eq!(got, vec![Ok(b"$C*00".to_vec())]);
        assert_eq!(lb.line(), b"$C*00");
        lb.push(b'x');
        assert!(lb.line().is_empty());
    }

    #[test]
    fn sentence_refuses_framing_bytes_in_the_body() {
        let mut s = heapless::String::<LINE_MAX>::new();
        assert!(sentence(&mut s, format_args!("A*B")).is_err());
        let mut tiny = heapless::String::<4>::new();
        assert!(sentence(&mut tiny, format_args!("ABCDEF")).is_err());
    }
}
