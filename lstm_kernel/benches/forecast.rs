//! Per-forecast latency of the fast kernel beside its baselines, in one run:
//! `cargo bench -p tipguard-lstm-kernel`.
//!
//! For each model (the paper's 19-unit 25 -> 5, and the 64-unit 100 -> 25 one):
//! - `tick/<path>`: what the supervisor pays per sample: `push` one sample, then `forecast`
//!   (cached projections), on every kernel path this CPU runs;
//! - `window/<path>`: `forecast_window`, the whole window projected again (faer);
//! - `naive_f32`: a straightforward f32 loop with libm activations;
//! - `reference_f64`: the f64 reference.
//!
//! The models are the golden fixtures' (random weights, the real sizes); the arithmetic
//! does not depend on the weights' values.

use std::hint::black_box;

use criterion::{Criterion, criterion_group, criterion_main};
use serde::Deserialize;
use tipguard_lstm_kernel::baseline::NaiveForecaster;
use tipguard_lstm_kernel::{Forecaster, KernelPath, ModelFile, reference};

#[derive(Deserialize)]
struct Fixture {
    model: serde_json::Value,
    cases: Vec<Case>,
}

#[derive(Deserialize)]
struct Case {
    window: Vec<Vec<f64>>,
}

fn load(name: &str) -> (ModelFile, Vec<f64>) {
    let path = format!(
        "{}/tests/fixtures/golden_{name}.json",
        env!("CARGO_MANIFEST_DIR")
    );
    let text = std::fs::read_to_string(&path).expect("fixture");
    let f: Fixture = serde_json::from_str(&text).expect("fixture JSON");
    let model = ModelFile::from_json_str(&f.model.to_string()).expect("fixture model");
    let window = f.cases[0].window.iter().flatten().copied().collect();
    (model, window)
}

fn bench_model(c: &mut Criterion, name: &str) {
    let (model, window) = load(name);
    let a = model.architecture;
    let window32: Vec<f32> = window.iter().map(|&x| x as f32).collect();
    let mut group = c.benchmark_group(format!(
        "forecast/{name}_h{}_in{}_out{}",
        a.hidden, a.input_len, a.output_len
    ));

    for path in KernelPath::ALL.into_iter().filter(|p| p.is_supported()) {
        let mut f = Forecaster::with_path(&model, path).expect("forecaster");
        for s in window32.chunks_exact(a.features) {
            f.push(s).expect("push");
        }
        let mut samples = window32.chunks_exact(a.features).cycle();
        group.bench_function(format!("tick/{path}"), |b| {
            b.iter(|| {
                f.push(black_box(samples.next().expect("cycle")))
                    .expect("push");
                black_box(f.forecast().expect("forecast")[0])
            })
        });
        group.bench_function(format!("window/{path}"), |b| {
            b.iter(|| black_box(f.forecast_window(black_box(&window32)).expect("forecast")[0]))
        });
    }

    let mut naive = NaiveForecaster::new(&model);
    group.bench_function("naive_f32", |b| {
        b.iter(|| {
            black_box(
                naive
                    .forecast_window(black_box(&window32))
                    .expect("forecast")[0],
            )
        })
    });
    group.bench_function("reference_f64", |b| {
        b.iter(|| black_box(reference::forecast(&model, black_box(&window)).expect("forecast")[0]))
    });
    group.finish();
}

fn forecasts(c: &mut Criterion) {
    bench_model(c, "paper");
    bench_model(c, "large");
}

criterion_group!(benches, forecasts);
criterion_main!(benches);
