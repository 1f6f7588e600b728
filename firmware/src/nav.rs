//! The navigation solution as a line: where the plant says the vehicle is.
//!
//! `$NAV,<x>,<y>,<vx>,<vy>*hh\r\n` with the framing of [`crate::line`]: position
//! (m) and velocity (m/s) in the field's frame, each the shortest decimal that
//! reads back as the same f32. The simulated world sends one when a vehicle
//! connects, so a vehicle that restarts mid-mission starts from where its plant
//! is, not from its configured start.
//!
//! Invariants: [`parse_nav`] returns only finite values, and every finite state
//! [`format_nav`] writes reads back bit for bit (-0 as 0).

use crate::decimal::parse_f32;
use crate::decimal::Shortest;
use crate::line::{self, LINE_MAX};
use core::fmt;

/// Name field of a navigation line.
pub const NAV: &str = "NAV";

/// Writes the navigation line of `position` and `velocity` into `out`; `Err`
/// for a non-finite value.
pub fn format_nav(
    out: &mut heapless::String<LINE_MAX>,
    position: [f32; 2],
    velocity: [f32; 2],
) -> Result<(), fmt::Error> {
    let [x, y, vx, vy] = [position[0], position[1], velocity[0], velocity[1]];
    if ![x, y, vx, vy].iter().all(|v| v.is_finite()) {
        return Err(fmt::Error);
    }
    let s = |v: f32| Shortest(v + 0.0);
    line::sentence(
        out,
        format_args!("{NAV},{},{},{},{}", s(x), s(y), s(vx), s(vy)),
    )
}

/// Reads a navigation line (without CR LF): position and velocity, or `None`.
pub fn parse_nav(line: &[u8]) -> Option<([f32; 2], [f32; 2])> {
    let body = line::verify(line).ok()?;
    let [name, x, y, vx, vy] = line::fields::<5>(body)?;
    if name != NAV {
        return None;
    }
    let mut v = [0.0f32; 4];
    for (slot, t) in v.iter_mut().zip([x, y, vx, vy]) {
        *slot = parse_f32(t.as_bytes()).filter(|f| f.is_finite())?;
    }
    Some(([v[0], v[1]], [v[2], v[3]]))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn states_read_back_bit_for_bit_and_bad_lines_are_refused() {
        let mut out = heapless::String::new();
        for (p, v) in [
            ([5.0, 9.0], [0.0, -0.0]),
            ([12.345_678, 1e-30], [-3.999_999_8, f32::MAX]),
        ] {
            format_nav(&mut out, p, v).unwrap();
            let (q, w) = parse_nav(out.trim_end().as_bytes()).unwrap();
            let bits = |a: [f32; 2]| a.map(|x| (x + 0.0).to_bits());
            assert_eq!((bits(q), bits(w)), (bits(p), bits(v)), "{out}");
        }
        assert!(format_nav(&mut out, [f32::NAN, 0.0], [0.0; 2]).is_err());
        for bad in [
            &b"$NAV,1,2,3*00"[..],
            b"$NAV,1,2,3,inf*00",
            b"$CTL,0,0,0*47",
        ] {
            assert_eq!(parse_nav(bad), None, "{bad:?}");
        }
    }
}
