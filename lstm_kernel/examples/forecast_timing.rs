//! Times one model's forecasts and prints one JSON line, for `benches/peers/forecast_peers.py`
//! to put beside ONNX Runtime:
//!
//! ```text
//! cargo run --release -p tipguard-lstm-kernel --example forecast_timing -- MODEL.json [ITERATIONS]
//! ```
//!
//! MODEL.json is a model file or a golden fixture (a `model` key). Each call is timed on its
//! own with the monotonic clock (about 20 ns of clock overhead is included); the fast
//! kernel is timed as the supervisor runs it, one `push` and one `forecast`.

use std::time::Instant;

use tipguard_lstm_kernel::baseline::NaiveForecaster;
use tipguard_lstm_kernel::{Forecaster, ModelFile, reference};

fn main() {
    if let Err(e) = run() {
        eprintln!("forecast_timing: {e}");
        std::process::exit(2);
    }
}

fn run() -> Result<(), Box<dyn std::error::Error>> {
    let mut args = std::env::args().skip(1);
    let path = args
        .next()
        .ok_or("usage: forecast_timing MODEL.json [ITERATIONS]")?;
    let iterations: usize = args.next().map_or(Ok(20_000), |s| s.parse())?;
    let text = std::fs::read_to_string(&path).map_err(|e| format!("{path}: {e}"))?;
    let value: serde_json::Value =
        serde_json::from_str(&text).map_err(|e| format!("{path}: {e}"))?;
    let model_text = match value.get("model") {
        Some(model) => model.to_string(),
        None => text,
    };
    let model = ModelFile::from_json_str(&model_text).map_err(|e| format!("{path}: {e}"))?;
    let a = model.architecture;

    // A deterministic raw stream around the normalisation mean.
    let mut state = 0x9e37_79b9_7f4a_7c15u64;
    let mut noise = move || {
        state ^= state << 13;
        state ^= state >> 7;
        state ^= state << 17;
        (state >> 40) as f64 / (1u64 << 24) as f64 * 2.0 - 1.0
    };
    let n = &model.normalisation;
    let stream: Vec<f64> = (0..(a.input_len + 64) * a.features)
        .map(|k| n.mean[k % a.features] + n.std[k % a.features] * noise())
        .collect();
    let stream32: Vec<f32> = stream.iter().map(|&x| x as f32).collect();
    let window = &stream[..a.input_len * a.features];
    let window32 = &stream32[..a.input_len * a.features];

    let mut fast = Forecaster::new(&model)?;
    for s in window32.chunks_exact(a.features) {
        fast.push(s)?;
    }
    let mut samples = stream32.chunks_exact(a.features).cycle();
    let fast_ns = time(iterations, || {
        fast.push(samples.next().unwrap_or_default()).ok();
        fast.forecast().map(|f| f[0]).unwrap_or(f32::NAN) as f64
    });
    let mut naive = NaiveForecaster::new(&model);
    let naive_ns = time(iterations / 4 + 1, || {
        naive
            .forecast_window(window32)
            .map(|f| f[0] as f64)
            .unwrap_or(f64::NAN)
    });
    let reference_ns = time(iterations / 20 + 1, || {
        reference::forecast(&model, window)
            .map(|f| f[0])
            .unwrap_or(f64::NAN)
    });

    println!(
        "{{\"model\":\"h{}_in{}_out{}\",\"path\":\"{}\",\"fast_median_ns\":{:.1},\"fast_p99_ns\":{:.1},\"naive_median_ns\":{:.1},\"reference_median_ns\":{:.1}}}",
        a.hidden,
        a.input_len,
        a.output_len,
        fast.path(),
        quantile(&fast_ns, 0.5),
        quantile(&fast_ns, 0.99),
        quantile(&naive_ns, 0.5),
        quantile(&reference_ns, 0.5),
    );
    Ok(())
}

/// Nanoseconds of each of `n` calls, after a warm-up; the results are summed into a sink so
/// the calls cannot be optimised away.
fn time(n: usize, mut f: impl FnMut() -> f64) -> Vec<f64> {
    let mut sink = 0.0;
    for _ in 0..n / 10 + 10 {
        sink += f();
    }
    let mut ns = Vec::with_capacity(n);
    for _ in 0..n {
        let t = Instant::now();
        sink += f();
        ns.push(t.elapsed().as_nanos() as f64);
    }
    std::hint::black_box(sink);
    ns.sort_by(f64::total_cmp);
    ns
}

fn quantile(sorted: &[f64], q: f64) -> f64 {
    sorted[((sorted.len() - 1) as f64 * q).round() as usize]
}
