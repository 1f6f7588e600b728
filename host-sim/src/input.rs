//! Reading user input: particle CSV files and sensor options, with messages that
//! name the line or option and the reason. Every failure here is a usage error
//! (exit code 2 in the CLI).

use cosearch_core::{BearingSensor, Domain, FilterConfig, ParticleFilter, State};
use std::fmt;
use std::path::Path;

/// Capacity of the CLI's particle filter.
pub const MAX_PARTICLES: usize = 16_384;
/// Capacity of the CLI's measurement grid.
pub const MAX_BINS: usize = 1024;

/// A filter large enough for any particle file the CLI accepts.
pub type CliFilter = ParticleFilter<MAX_PARTICLES>;

/// Bad user input, with a message fit for stderr.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct InputError(pub String);

impl fmt::Display for InputError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(&self.0)
    }
}

impl std::error::Error for InputError {}

fn err(msg: impl Into<String>) -> InputError {
    InputError(msg.into())
}

/// One row of a particle file.
#[derive(Debug, Clone, Copy, serde::Deserialize)]
struct Row {
    x: f32,
    y: f32,
    weight: f32,
}

/// Reads `x,y,weight` rows (header required; weights need not be normalized).
/// A row with a non-finite or negative value is rejected with its line number.
pub fn read_particles(path: &Path) -> Result<(Vec<State<2>>, Vec<f32>), InputError> {
    let file = std::fs::File::open(path).map_err(|e| err(format!("{}: {e}", path.display())))?;
    parse_particles(file, &path.display().to_string())
}

/// [`read_particles`] from any reader; `name` is used in messages.
pub fn parse_particles(
    reader: impl std::io::Read,
    name: &str,
) -> Result<(Vec<State<2>>, Vec<f32>), InputError> {
    let mut rdr = csv::ReaderBuilder::new()
        .trim(csv::Trim::All)
        .from_reader(reader);
    let headers = rdr
        .headers()
        .map_err(|e| err(format!("{name}: {e}")))?
        .clone();
    let names: Vec<&str> = headers.iter().collect();
    if names != ["x", "y", "weight"] {
        return Err(err(format!(
            "{name}: header must be `x,y,weight`, found `{}`",
            names.join(",")
        )));
    }
    let (mut states, mut weights) = (Vec::new(), Vec::new());
    for record in rdr.records() {
        let record = record.map_err(|e| err(format!("{name}: {e}")))?;
        let line = record.position().map_or(0, |p| p.line());
        let row: Row = record
            .deserialize(Some(&headers))
            .map_err(|e| err(format!("{name}:{line}: {e}")))?;
        if !(row.x.is_finite() && row.y.is_finite()) {
            return Err(err(format!("{name}:{line}: position is not finite")));
        }
        if !(row.weight.is_finite() && row.weight >= 0.0) {
            return Err(err(format!(
                "{name}:{line}: weight must be finite and >= 0, got {}",
                row.weight
            )));
        }
        if states.len() == MAX_PARTICLES {
            return Err(err(format!("{name}: more than {MAX_PARTICLES} particles")));
        }
        states.push(State::<2>::new(row.x, row.y));
        weights.push(row.weight);
    }
    if states.is_empty() {
        return Err(err(format!("{name}: no particles")));
    }
    if weights.iter().all(|&w| w == 0.0) {
        return Err(err(format!("{name}: all weights are zero")));
    }
    Ok((states, weights))
}

/// A filter holding the given particles, on a domain that is their bounding box
/// grown by 1 m (the domain only bounds where particles may go; far from the origin,
/// where 1 m is below f32 resolution, by a few units in the last place instead).
pub fn filter_from(states: &[State<2>], weights: &[f32]) -> Result<Box<CliFilter>, InputError> {
    let (mut lo, mut hi) = ([f32::INFINITY; 2], [f32::NEG_INFINITY; 2]);
    for s in states {
        for a in 0..2 {
            lo[a] = lo[a].min(s[a]);
            hi[a] = hi[a].max(s[a]);
        }
    }
    let pad = |v: f32| 1.0f32.max(4.0 * f32::EPSILON * v.abs());
    let domain = Domain::new(
        lo.map(|v| (v - pad(v)).max(-f32::MAX)),
        hi.map(|v| (v + pad(v)).min(f32::MAX)),
    )
    .map_err(|_| {
        err(format!(
            "particles span [{}, {}] x [{}, {}]: too wide for f32 (the width must be finite)",
            lo[0], hi[0], lo[1], hi[1]
        ))
    })?;
    CliFilter::from_particles(domain, FilterConfig::default(), states, weights)
        .map(Box::new)
        .map_err(|e| err(e.to_string()))
}

/// Which bearing noise model.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum SensorKind {
    /// The paper's bounded modified Gaussian on [-pi, pi).
    Bounded,
    /// Wrapped Gaussian with an outlier weight.
    Wrapped,
}

/// Builds the bearing sensor; `--outlier` only applies to the wrapped model.
pub fn sensor(
    kind: SensorKind,
    sigma: f32,
    outlier: Option<f32>,
) -> Result<BearingSensor, InputError> {
    let built = match (kind, outlier) {
        (SensorKind::Bounded, Some(_)) => {
            return Err(err("--outlier applies to --sensor wrapped only"))
        }
        (SensorKind::Bounded, None) => BearingSensor::bounded(sigma),
        (SensorKind::Wrapped, e) => BearingSensor::wrapped(sigma, e.unwrap_or(0.0)),
    };
    built.map_err(|e| err(format!("sensor: {e}")))
}

/// Parses `X,Y` into two finite numbers (a clap value parser).
pub fn parse_point(s: &str) -> Result<[f32; 2], String> {
    let (x, y) = s
        .split_once(',')
        .ok_or_else(|| format!("expected X,Y, got {s:?}"))?;
    let p = |v: &str| {
        v.trim()
            .parse::<f32>()
            .ok()
            .filter(|v| v.is_finite())
            .ok_or_else(|| format!("{v:?} is not a finite number"))
    };
    Ok([p(x)?, p(y)?])
}

/// Parses `X1,Y1:X2,Y2` (a clap value parser).
pub fn parse_pair(s: &str) -> Result<[[f32; 2]; 2], String> {
    let (a, b) = s
        .split_once(':')
        .ok_or_else(|| format!("expected X1,Y1:X2,Y2, got {s:?}"))?;
    Ok([parse_point(a)?, parse_point(b)?])
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rejects_bad_rows_with_their_line() {
        let bad = [
            (
                "x,y,weight\n1,2,0.5\n3,nan,1\n",
                ":3: position is not finite",
            ),
            ("x,y,weight\n1,2,-1\n", ":2: weight must be finite"),
            ("x,y,weight\n1,2,inf\n", ":2: weight must be finite"),
            ("x,y,weight\n1,2\n", "x.csv"),
            ("a,b,c\n1,2,3\n", "header must be"),
            ("x,y,weight\n", "no particles"),
            ("x,y,weight\n1,2,0\n", "all weights are zero"),
            ("x,y,weight\n1,2,abc\n", ":2:"),
        ];
        for (text, want) in bad {
            let e = parse_particles(text.as_bytes(), "x.csv").unwrap_err();
            assert!(e.0.contains(want), "{text:?}: {e}");
        }
        let (s, w) =
            parse_particles("x,y,weight\n1,2,3\n 4 , 5 , 0\n".as_bytes(), "x.csv").unwrap();
        assert_eq!((s.len(), w.clone()), (2, vec![3.0, 0.0]));
        let f = filter_from(&s, &w).unwrap();
        assert_eq!(f.len(), 2);
    }

    #[test]
    fn parses_points_and_pairs() {
        assert_eq!(parse_point("1.5, -2").unwrap(), [1.5, -2.0]);
        assert!(parse_point("1").is_err());
        assert!(parse_point("1,inf").is_err());
        assert_eq!(parse_pair("1,2:3,4").unwrap(), [[1.0, 2.0], [3.0, 4.0]]);
        assert!(parse_pair("1,2").is_err());
    }
}
