//! Generates `$OUT_DIR/paper.rs`: the paper scenario of `presets/paper.toml` as
//! Rust constants, so the flight missions, the benchmarks and the host simulator
//! read every default from that one file. A key that is missing or of the wrong
//! type stops the build with the key's name.

use std::{env, fs, path::PathBuf};

const PRESET: &str = "../presets/paper.toml";

fn main() {
    println!("cargo:rerun-if-changed=build.rs");
    println!("cargo:rerun-if-changed={PRESET}");
    let text = fs::read_to_string(PRESET).expect("presets/paper.toml is readable");
    let preset = Preset(text.parse().expect("presets/paper.toml is valid TOML"));
    let out = PathBuf::from(env::var_os("OUT_DIR").expect("cargo sets OUT_DIR"));
    fs::write(out.join("paper.rs"), preset.generate()).expect("OUT_DIR is writable");
}

/// The parsed preset, read by dotted key paths.
struct Preset(toml::Table);

impl Preset {
    fn get(&self, path: &str) -> &toml::Value {
        let mut keys = path.split('.');
        let first = keys.next().unwrap_or_default();
        let mut v = self.0.get(first);
        for key in keys {
            v = v.and_then(|v| v.get(key));
        }
        v.unwrap_or_else(|| panic!("presets/paper.toml lacks {path}"))
    }

    /// A finite number as an f32 literal.
    fn f32(&self, path: &str) -> String {
        f32_literal(self.get(path), path)
    }

    /// A boolean.
    fn bool(&self, path: &str) -> String {
        match self.get(path).as_bool() {
            Some(b) => b.to_string(),
            None => panic!("presets/paper.toml: {path} is not a boolean"),
        }
    }

    /// A non-negative integer.
    fn int(&self, path: &str) -> String {
        match self.get(path).as_integer() {
            Some(i) if i >= 0 => i.to_string(),
            _ => panic!("presets/paper.toml: {path} is not a non-negative integer"),
        }
    }

    /// A pair of numbers as `[f32; 2]`.
    fn pair(&self, path: &str) -> String {
        pair_literal(self.get(path), path)
    }

    /// A string key mapped to the Rust path of its variant.
    fn choice(&self, path: &str, variants: &[(&str, &str)]) -> String {
        let name = self
            .get(path)
            .as_str()
            .unwrap_or_else(|| panic!("presets/paper.toml: {path} is not a string"));
        variants
            .iter()
            .find(|(n, _)| *n == name)
            .map(|(_, rust)| rust.to_string())
            .unwrap_or_else(|| {
                panic!("presets/paper.toml: {path} = {name:?} is not one of {variants:?}")
            })
    }

    fn prior(&self) -> String {
        match self
            .choice("prior.kind", &[("uniform", "u"), ("gaussian", "g")])
            .as_str()
        {
            "u" => "PriorSpec::Uniform".into(),
            _ => format!(
                "PriorSpec::Gaussian {{ mean: {}, std: {} }}",
                self.pair("prior.mean"),
                self.pair("prior.std")
            ),
        }
    }

    fn starts(&self) -> (usize, String) {
        let starts = self
            .get("team.starts")
            .as_array()
            .unwrap_or_else(|| panic!("presets/paper.toml: team.starts is not an array"));
        let pairs: Vec<String> = starts
            .iter()
            .map(|p| pair_literal(p, "team.starts"))
            .collect();
        (pairs.len(), format!("[{}]", pairs.join(", ")))
    }

    fn generate(&self) -> String {
        let params = format!(
            "Params {{
    dt: {dt},
    field: Field {{ lo: {lo}, hi: {hi} }},
    prior: {prior},
    sensor: SensorSpec {{ model: {model}, sigma: {sigma}, outlier: {outlier}, range: None }},
    dynamics: DynamicsSpec {{ u_max: {u_max}, v_max: {v_max} }},
    filter: FilterSpec {{
        particles: {particles},
        resampler: {resampler},
        neff_fraction: {neff_fraction},
        roughening: {roughening},
        monitor: {monitor},
    }},
    mi: MiSpec {{ bins: {bins}, pair_bins: {pair_bins}, method: {method} }},
    planner: PlannerSpec {{
        d_min: {d_min},
        gamma: {gamma},
        beta0: {beta0},
        alpha: {alpha},
        eps: {eps},
        settle: {settle},
        round_cap: {round_cap},
        timeout_ticks: {timeout_ticks},
        coarse: {coarse},
        max_evals: {max_evals},
        sweeps: {sweeps},
        navigation_error_m: 0.0,
        tracking_error_m: 0.0,
    }},
}}",
            dt = self.f32("dt"),
            lo = self.pair("field.lo"),
            hi = self.pair("field.hi"),
            prior = self.prior(),
            model = self.choice(
                "sensor.model",
                &[
                    ("bounded", "SensorModel::Bounded"),
                    ("wrapped", "SensorModel::Wrapped")
                ]
            ),
            sigma = self.f32("sensor.sigma"),
            outlier = self.f32("sensor.outlier"),
            u_max = self.f32("dynamics.u_max"),
            v_max = self.f32("dynamics.v_max"),
            particles = self.int("filter.particles"),
            resampler = self.choice(
                "filter.resampler",
                &[
                    ("residual", "ResamplerName::Residual"),
                    ("systematic", "ResamplerName::Systematic")
                ]
            ),
            neff_fraction = self.f32("filter.neff_fraction"),
            roughening = self.f32("filter.roughening"),
            monitor = self.bool("filter.monitor"),
            bins = self.int("mi.bins"),
            pair_bins = self.int("mi.pair_bins"),
            method = self.choice(
                "mi.method",
                &[
                    ("fast", "MethodName::Fast"),
                    ("direct", "MethodName::Direct")
                ]
            ),
            d_min = self.f32("planner.d_min"),
            gamma = self.f32("planner.gamma"),
            beta0 = self.f32("planner.beta0"),
            alpha = self.f32("planner.alpha"),
            eps = self.f32("planner.eps"),
            settle = self.f32("planner.settle"),
            round_cap = self.int("planner.round_cap"),
            timeout_ticks = self.int("planner.timeout_ticks"),
            coarse = self.int("planner.coarse"),
            max_evals = self.int("planner.max_evals"),
            sweeps = self.int("planner.sweeps"),
        );
        let (team, starts) = self.starts();
        // (name, type, value, doc) of the mission's own constants.
        let mission = [
            (
                "STEPS",
                "u32".to_string(),
                self.int("steps"),
                "Time steps T.",
            ),
            (
                "SEED",
                "u64".into(),
                self.int("seed"),
                "World seed of a single run (`cosearch run`) and of the flight missions.",
            ),
            (
                "TARGET",
                "[f32; 2]".into(),
                self.pair("target.position"),
                "Single-run target, metres.",
            ),
            (
                "STARTS",
                format!("[[f32; 2]; {team}]"),
                starts,
                "Team start positions, at rest (a team of n takes the first n).",
            ),
            (
                "D_SIDE",
                "f32".into(),
                self.f32("localization.d_side"),
                "Side of the square D centred on the estimate, metres.",
            ),
            (
                "P_THRESHOLD",
                "f32".into(),
                self.f32("localization.p_threshold"),
                "P(D) that counts as localized.",
            ),
            (
                "ENTROPY_CELL",
                "f32".into(),
                self.f32("localization.entropy_cell"),
                "Side of the entropy histogram's cells, metres.",
            ),
        ];
        let mut s = String::from(
            "// Generated by config/build.rs from presets/paper.toml: edit that file.\n\n\
             /// Every vehicle's parameters in the paper scenario.\n",
        );
        s += &format!("pub const PARAMS: Params = {params};\n");
        for (name, ty, value, doc) in mission {
            s += &format!("\n/// {doc}\npub const {name}: {ty} = {value};\n");
        }
        s
    }
}

fn number(v: &toml::Value, what: &str) -> f64 {
    let x = v
        .as_float()
        .or_else(|| v.as_integer().map(|i| i as f64))
        .unwrap_or_else(|| panic!("presets/paper.toml: {what} is not a number"));
    assert!(
        (x as f32).is_finite(),
        "presets/paper.toml: {what} is not a finite f32"
    );
    x
}

fn f32_literal(v: &toml::Value, what: &str) -> String {
    format!("{:?}", number(v, what) as f32)
}

fn pair_literal(v: &toml::Value, what: &str) -> String {
    match v.as_array().map(Vec::as_slice) {
        Some([x, y]) => format!("[{}, {}]", f32_literal(x, what), f32_literal(y, what)),
        _ => panic!("presets/paper.toml: {what} is not a pair of numbers"),
    }
}
