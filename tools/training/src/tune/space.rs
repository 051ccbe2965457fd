//! The search space of `tipguard tune`: which hyperparameters vary, over what, and the
//! Hyperband budget, as one TOML file the user edits (`models/tune_space.toml` ships the
//! paper's Table 1 as far as the single-layer kernel can run it).
//!
//! ```toml
//! [budget]                 # epochs: the budget of one trial
//! min_epochs = 20
//! max_epochs = 100
//! eta = 2.236              # successive halving keeps 1/eta of the configurations
//! [parameters]
//! hidden = { int = [4, 64], log = true }
//! input_len = { choices = [25, 50, 100] }
//! output_len = { choices = [5, 10] }
//! step = { choices = [10, 1] }
//! dropout = { float = [0.0, 0.3] }
//! learning_rate = { float = [3e-4, 3e-3], log = true }
//! ```
//!
//! A parameter not named keeps the paper's value ([`Config::paper`]); one may also be fixed
//! with `{ value = 19 }`. Every configuration maps to a point of the unit cube (one
//! coordinate per varying parameter; a choice is its index), the space BOHB's density model
//! works in.

use std::collections::BTreeMap;

use serde::Deserialize;

/// Most successive-halving stages a budget may have.
pub const MAX_STAGES: usize = 20;

/// Names of the hyperparameters a configuration sets, in the order of the unit vector.
pub const NAMES: [&str; 6] = [
    "hidden",
    "input_len",
    "output_len",
    "step",
    "dropout",
    "learning_rate",
];

/// One training configuration: the values of [`NAMES`].
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, Deserialize)]
pub struct Config {
    /// LSTM hidden units.
    pub hidden: usize,
    /// Input window, samples.
    pub input_len: usize,
    /// Forecast horizon, samples.
    pub output_len: usize,
    /// Samples between training windows (1: every sample).
    pub step: usize,
    /// Dropout probability.
    pub dropout: f64,
    /// Adam's learning rate.
    pub learning_rate: f64,
}

impl Config {
    /// The paper's best configuration: 19 units, 25 in, 5 out, step 10, no dropout, 1e-3.
    pub fn paper() -> Config {
        Config {
            hidden: 19,
            input_len: 25,
            output_len: 5,
            step: 10,
            dropout: 0.0,
            learning_rate: 1e-3,
        }
    }

    /// The configuration as `name=value` pairs, for tables and logs.
    pub fn describe(&self) -> String {
        format!(
            "hidden={} input_len={} output_len={} step={} dropout={:.3} learning_rate={:.2e}",
            self.hidden,
            self.input_len,
            self.output_len,
            self.step,
            self.dropout,
            self.learning_rate
        )
    }

    fn get(&self, name: &str) -> f64 {
        match name {
            "hidden" => self.hidden as f64,
            "input_len" => self.input_len as f64,
            "output_len" => self.output_len as f64,
            "step" => self.step as f64,
            "dropout" => self.dropout,
            _ => self.learning_rate,
        }
    }

    fn set(&mut self, name: &str, v: f64) {
        match name {
            "hidden" => self.hidden = v as usize,
            "input_len" => self.input_len = v as usize,
            "output_len" => self.output_len = v as usize,
            "step" => self.step = v as usize,
            "dropout" => self.dropout = v,
            _ => self.learning_rate = v,
        }
    }
}

/// The range of one hyperparameter.
#[derive(Debug, Clone, PartialEq)]
pub enum Domain {
    /// Held at one value.
    Fixed(f64),
    /// An integer in `[lo, hi]`, uniform or uniform in log.
    Int {
        /// Smallest value.
        lo: i64,
        /// Largest value.
        hi: i64,
        /// Uniform in log space.
        log: bool,
    },
    /// A real number in `[lo, hi]`, uniform or uniform in log.
    Float {
        /// Smallest value.
        lo: f64,
        /// Largest value.
        hi: f64,
        /// Uniform in log space.
        log: bool,
    },
    /// One of a list (unordered for the density model).
    Choice(Vec<f64>),
}

/// How a varying parameter enters the density model.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Kind {
    /// Ordered, a coordinate in `[0, 1]` (integers too, rounded when decoded).
    Continuous,
    /// One of `n` unordered choices, coordinate = index.
    Categorical(usize),
}

/// Hyperband's budget: epochs per trial from `min_epochs` to `max_epochs`, each
/// successive-halving stage keeping `1/eta` of its configurations for `eta` times the epochs.
#[derive(Debug, Clone, Copy, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Budget {
    /// Epochs of the first stage of the most aggressive bracket.
    pub min_epochs: f64,
    /// Epochs of every bracket's last stage.
    pub max_epochs: f64,
    /// Halving rate, > 1 (Hyperband's and BOHB's default: 3).
    pub eta: f64,
}

impl Budget {
    /// Whole epochs of the full budget (every bracket's last stage).
    pub fn full_epochs(&self) -> usize {
        self.max_epochs.round().max(1.0) as usize
    }
}

/// A search space: budget and one domain per name of [`NAMES`].
#[derive(Debug, Clone, PartialEq)]
pub struct Space {
    /// The budget.
    pub budget: Budget,
    /// `(name, domain)` in the order of [`NAMES`].
    pub params: Vec<(&'static str, Domain)>,
}

/// Why a search-space file was refused.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum SpaceError {
    /// Not TOML of the expected shape.
    #[error("search space: {0}")]
    Parse(String),
    /// A parameter or budget value is outside what training accepts.
    #[error("search space: {key}: {value} is not allowed ({allowed})")]
    Value {
        /// The key, e.g. `parameters.hidden`.
        key: String,
        /// What the file said.
        value: String,
        /// What would be accepted.
        allowed: &'static str,
    },
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct File {
    budget: Budget,
    #[serde(default)]
    parameters: BTreeMap<String, RawDomain>,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawDomain {
    value: Option<f64>,
    int: Option<[i64; 2]>,
    float: Option<[f64; 2]>,
    choices: Option<Vec<f64>>,
    #[serde(default)]
    log: bool,
}

/// What each parameter may take: (smallest, largest, integer); the sizes are the model
/// file's limits (`tipguard_lstm_kernel::limits`).
fn limits(name: &str) -> (f64, f64, bool, &'static str) {
    match name {
        "hidden" => (1.0, 256.0, true, "an integer from 1 to 256"),
        "input_len" => (1.0, 1000.0, true, "an integer from 1 to 1000"),
        "output_len" => (1.0, 100.0, true, "an integer from 1 to 100"),
        "step" => (1.0, 4096.0, true, "an integer from 1 to 4096"),
        "dropout" => (0.0, 0.95, false, "from 0 to 0.95"),
        _ => (1e-6, 1.0, false, "from 1e-6 to 1"),
    }
}

impl Space {
    /// Reads a search space from TOML text.
    pub fn from_toml(text: &str) -> Result<Space, SpaceError> {
        let file: File = toml::from_str(text).map_err(|e| SpaceError::Parse(e.to_string()))?;
        let b = file.budget;
        let bad = |key: &str, value: String, allowed| SpaceError::Value {
            key: key.to_string(),
            value,
            allowed,
        };
        if !(b.min_epochs >= 1.0 && b.min_epochs.is_finite()) {
            return Err(bad(
                "budget.min_epochs",
                b.min_epochs.to_string(),
                "1 or more",
            ));
        }
        if !(b.max_epochs >= b.min_epochs && b.max_epochs <= 100_000.0) {
            return Err(bad(
                "budget.max_epochs",
                b.max_epochs.to_string(),
                "min_epochs to 100000",
            ));
        }
        if !(b.eta > 1.0 && b.eta <= 100.0) {
            return Err(bad(
                "budget.eta",
                b.eta.to_string(),
                "more than 1, at most 100",
            ));
        }
        // Whole epochs: every stage must have more than the one before it, and a schedule
        // of more than MAX_STAGES stages is a mistake (an eta of 1.0000001), not a search.
        let stages = (b.max_epochs / b.min_epochs).ln() / b.eta.ln();
        if stages > MAX_STAGES as f64 {
            return Err(bad(
                "budget.eta",
                b.eta.to_string(),
                "large enough for at most 20 stages between min_epochs and max_epochs",
            ));
        }
        let epochs: Vec<usize> = super::hyperband::budgets(&b)
            .iter()
            .map(|e| e.round().max(1.0) as usize)
            .collect();
        if epochs.windows(2).any(|w| w[0] >= w[1]) {
            return Err(bad(
                "budget.eta",
                format!("{} (stages of {epochs:?} epochs)", b.eta),
                "large enough that each stage has more whole epochs than the one before",
            ));
        }
        let mut raw = file.parameters;
        if let Some(unknown) = raw.keys().find(|k| !NAMES.contains(&k.as_str())) {
            return Err(bad(
                &format!("parameters.{unknown}"),
                "a parameter".into(),
                "hidden, input_len, output_len, step, dropout or learning_rate",
            ));
        }
        let paper = Config::paper();
        let mut params = Vec::new();
        for name in NAMES {
            let key = format!("parameters.{name}");
            let (min, max, integer, allowed) = limits(name);
            let ok = |v: f64| v >= min && v <= max && (!integer || v.fract() == 0.0);
            let domain = match raw.remove(name) {
                None => Domain::Fixed(paper.get(name)),
                Some(r) => {
                    let given = [
                        r.value.is_some(),
                        r.int.is_some(),
                        r.float.is_some(),
                        r.choices.is_some(),
                    ];
                    if given.iter().filter(|&&g| g).count() != 1 {
                        return Err(bad(
                            &key,
                            "a domain".into(),
                            "exactly one of value, int, float or choices",
                        ));
                    }
                    if let Some(v) = r.value {
                        if !ok(v) {
                            return Err(bad(&key, v.to_string(), allowed));
                        }
                        Domain::Fixed(v)
                    } else if let Some([lo, hi]) = r.int {
                        if !integer {
                            return Err(bad(&key, "int".into(), "float or choices"));
                        }
                        if lo > hi || !ok(lo as f64) || !ok(hi as f64) {
                            return Err(bad(&key, format!("[{lo}, {hi}]"), allowed));
                        }
                        Domain::Int { lo, hi, log: r.log }
                    } else if let Some([lo, hi]) = r.float {
                        if integer {
                            return Err(bad(&key, "float".into(), "int or choices"));
                        }
                        if lo > hi || !ok(lo) || !ok(hi) || (r.log && lo <= 0.0) {
                            return Err(bad(&key, format!("[{lo}, {hi}]"), allowed));
                        }
                        Domain::Float { lo, hi, log: r.log }
                    } else {
                        let c = r.choices.unwrap_or_default();
                        if c.is_empty() {
                            return Err(bad(&key, "[]".into(), "at least one choice"));
                        }
                        if let Some(v) = c.iter().find(|&&v| !ok(v)) {
                            return Err(bad(&key, v.to_string(), allowed));
                        }
                        Domain::Choice(c)
                    }
                }
            };
            params.push((name, domain));
        }
        Ok(Space { budget: b, params })
    }

    /// How each varying parameter enters the density model, in the unit vector's order.
    pub fn kinds(&self) -> Vec<Kind> {
        self.varying().map(|(_, _, k)| k).collect()
    }

    fn varying(&self) -> impl Iterator<Item = (&'static str, &Domain, Kind)> {
        self.params.iter().filter_map(|(n, d)| match d {
            Domain::Fixed(_) => None,
            Domain::Choice(c) if c.len() == 1 => None,
            Domain::Int { lo, hi, .. } if lo == hi => None,
            Domain::Choice(c) => Some((*n, d, Kind::Categorical(c.len()))),
            _ => Some((*n, d, Kind::Continuous)),
        })
    }

    /// Dimension of the unit vector (the varying parameters).
    pub fn dim(&self) -> usize {
        self.varying().count()
    }

    /// The configuration at a point of the unit cube (`x.len() == dim()`); continuous
    /// coordinates are clamped to `[0, 1]`, categorical ones are choice indices.
    pub fn decode(&self, x: &[f64]) -> Config {
        let mut c = Config::paper();
        for (name, d) in &self.params {
            match d {
                Domain::Fixed(v) => c.set(name, *v),
                Domain::Choice(ch) if ch.len() == 1 => c.set(name, ch[0]),
                Domain::Int { lo, hi, .. } if lo == hi => c.set(name, *lo as f64),
                _ => {}
            }
        }
        for ((name, d, _), &u) in self.varying().zip(x) {
            let v = match d {
                Domain::Int { lo, hi, log } => {
                    // [lo - 0.5, hi + 0.5] rounds to every integer with the same width (as
                    // ConfigSpace maps integers), so the endpoints are not drawn half as often.
                    let (lo, hi, u) = (*lo as f64, *hi as f64, u.clamp(0.0, 1.0));
                    let (a, b) = (lo - 0.5, hi + 0.5);
                    let v = if *log {
                        (a.ln() + u * (b.ln() - a.ln())).exp()
                    } else {
                        a + u * (b - a)
                    };
                    v.round().clamp(lo, hi)
                }
                Domain::Float { lo, hi, log } => {
                    let u = u.clamp(0.0, 1.0);
                    if *log {
                        (lo.ln() + u * (hi.ln() - lo.ln())).exp().clamp(*lo, *hi)
                    } else {
                        lo + u * (hi - lo)
                    }
                }
                Domain::Choice(ch) => ch[(u.max(0.0) as usize).min(ch.len() - 1)],
                Domain::Fixed(v) => *v,
            };
            c.set(name, v);
        }
        c
    }

    /// The unit-cube point of a configuration (the inverse of [`Space::decode`] up to the
    /// rounding of integers); a categorical coordinate is the index of the value, or 0.
    pub fn encode(&self, c: &Config) -> Vec<f64> {
        self.varying()
            .map(|(name, d, _)| {
                let v = c.get(name);
                let unit = |lo: f64, hi: f64, log: bool| {
                    if hi <= lo {
                        0.0
                    } else if log {
                        ((v.ln() - lo.ln()) / (hi.ln() - lo.ln())).clamp(0.0, 1.0)
                    } else {
                        ((v - lo) / (hi - lo)).clamp(0.0, 1.0)
                    }
                };
                match d {
                    Domain::Int { lo, hi, log } => unit(*lo as f64 - 0.5, *hi as f64 + 0.5, *log),
                    Domain::Float { lo, hi, log } => unit(*lo, *hi, *log),
                    Domain::Choice(ch) => ch.iter().position(|&x| x == v).unwrap_or(0) as f64,
                    Domain::Fixed(_) => 0.0,
                }
            })
            .collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const PAPER: &str = include_str!("../../../../models/tune_space.toml");

    #[test]
    fn the_shipped_space_reads_and_round_trips_its_configurations() {
        let s = Space::from_toml(PAPER).unwrap();
        assert_eq!(s.dim(), 6);
        let x = s.encode(&Config::paper());
        let c = s.decode(&x);
        // The learning rate goes through a logarithm and back: equal to an ulp or two.
        assert!((c.learning_rate / 1e-3 - 1.0).abs() < 1e-12, "{c:?}");
        assert_eq!(
            Config {
                learning_rate: 1e-3,
                ..c
            },
            Config::paper()
        );
        let corner = s.decode(&[1.0, 2.0, 1.0, 1.0, 1.0, 1.0]);
        assert_eq!((corner.hidden, corner.input_len, corner.step), (64, 100, 1));
    }

    #[test]
    fn every_integer_of_a_range_is_drawn_as_often() {
        let s = Space::from_toml(
            "[budget]\nmin_epochs = 1\nmax_epochs = 9\neta = 3\n\
             [parameters]\nhidden = { int = [4, 7] }\n",
        )
        .unwrap();
        let mut counts = [0usize; 4];
        let n = 4000;
        for i in 0..n {
            let c = s.decode(&[(i as f64 + 0.5) / n as f64]);
            counts[c.hidden - 4] += 1;
        }
        assert_eq!(counts, [1000; 4]);
    }

    #[test]
    fn an_unnamed_parameter_keeps_the_papers_value() {
        let s = Space::from_toml(
            "[budget]\nmin_epochs = 1\nmax_epochs = 9\neta = 3\n\
             [parameters]\nhidden = { int = [4, 8] }\n",
        )
        .unwrap();
        assert_eq!(s.dim(), 1);
        let c = s.decode(&[1.0]);
        assert_eq!(
            c,
            Config {
                hidden: 8,
                ..Config::paper()
            }
        );
    }

    #[test]
    fn a_bad_file_names_the_key() {
        let head = "[budget]\nmin_epochs = 1\nmax_epochs = 9\neta = 3\n[parameters]\n";
        for (body, key) in [
            ("hidden = { int = [0, 8] }", "parameters.hidden"),
            ("units = { int = [4, 8] }", "parameters.units"),
            ("dropout = { int = [0, 1] }", "parameters.dropout"),
            ("hidden = { value = 4, int = [4, 8] }", "parameters.hidden"),
            (
                "learning_rate = { float = [0.0, 0.1], log = true }",
                "parameters.learning_rate",
            ),
            ("step = { choices = [] }", "parameters.step"),
        ] {
            let e = Space::from_toml(&format!("{head}{body}\n")).unwrap_err();
            assert!(e.to_string().contains(key), "{body}: {e}");
        }
        let e =
            Space::from_toml("[budget]\nmin_epochs = 10\nmax_epochs = 9\neta = 3\n").unwrap_err();
        assert!(e.to_string().contains("budget.max_epochs"), "{e}");
        let e =
            Space::from_toml("[budget]\nmin_epochs = 1\nmax_epochs = 9\neta = 1\n").unwrap_err();
        assert!(e.to_string().contains("budget.eta"), "{e}");
        let e = Space::from_toml("[budget]\nmin_epochs = 1\nmax_epochs = 9\neta = 1.0000001\n")
            .unwrap_err();
        assert!(e.to_string().contains("budget.eta"), "{e}");
        let e =
            Space::from_toml("[budget]\nmin_epochs = 1\nmax_epochs = 3\neta = 1.2\n").unwrap_err();
        assert!(
            e.to_string().contains("each stage has more whole epochs"),
            "{e}"
        );
        assert!(matches!(
            Space::from_toml("budget = 3"),
            Err(SpaceError::Parse(_))
        ));
    }
}
