//! Loading the golden fixtures made by `scripts/make_golden.py` (PyTorch, float64).

// Each test binary uses a part of this module.
#![allow(dead_code)]

use std::path::PathBuf;

use serde::Deserialize;
use tipguard_lstm_kernel::ModelFile;

/// One fixture: a model and PyTorch's forecasts for a few raw windows.
pub struct Golden {
    pub name: &'static str,
    pub model: ModelFile,
    pub cases: Vec<Case>,
}

/// A raw window (row-major `input_len x features`) and PyTorch's forecast (row-major
/// `output_len x features`, normalised units).
pub struct Case {
    pub window: Vec<f64>,
    pub forecast: Vec<f64>,
}

#[derive(Deserialize)]
struct RawCase {
    window: Vec<Vec<f64>>,
    forecast: Vec<Vec<f64>>,
}

#[derive(Deserialize)]
struct RawGolden {
    model: serde_json::Value,
    cases: Vec<RawCase>,
}

pub const NAMES: [&str; 4] = ["paper", "large", "tiny", "odd"];

pub fn fixture_path(name: &str) -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join(format!("tests/fixtures/golden_{name}.json"))
}

pub fn load(name: &'static str) -> Golden {
    let text = std::fs::read_to_string(fixture_path(name)).expect("fixture readable");
    let raw: RawGolden = serde_json::from_str(&text).expect("fixture is JSON");
    let model = ModelFile::from_json_str(&raw.model.to_string()).expect("fixture model is valid");
    let cases = raw
        .cases
        .into_iter()
        .map(|c| Case {
            window: c.window.into_iter().flatten().collect(),
            forecast: c.forecast.into_iter().flatten().collect(),
        })
        .collect();
    Golden { name, model, cases }
}

pub fn all() -> Vec<Golden> {
    NAMES.into_iter().map(load).collect()
}

pub fn max_abs_diff(a: impl IntoIterator<Item = f64>, b: &[f64]) -> f64 {
    a.into_iter()
        .zip(b)
        .map(|(x, y)| (x - y).abs())
        .fold(0.0, f64::max)
}
