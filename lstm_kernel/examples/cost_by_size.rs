//! The forecast's cost against model size (issue 32): for each hidden width and input window,
//! a model of PyTorch-initialised random weights (6 features, 5 outputs, and the large
//! fixture's 25), timed as the supervisor runs it (one `push` and one `forecast` a tick) on
//! every kernel path this CPU has. Prints one Markdown row per model and path: the median
//! tick, the multiply-adds a tick (the recurrent products of every encoder step, the new
//! sample's input projection, the decoder's input projection and steps, the dense layer) and
//! the rate they ran at, so a row shows whether a size is compute-bound or bound by the
//! recurrence's latency and its weights' cache level.
//!
//! ```text
//! cargo run --release -p tipguard-lstm-kernel --example cost_by_size -- [ITERATIONS [HIDDEN]]
//! ```
//!
//! With HIDDEN, only the models of that width (for a profiler: `perf stat` on one size).
//!
//! ```text
//! cargo run --release -p tipguard-lstm-kernel --example cost_by_size -- ITERATIONS schedules
//! ```
//!
//! prints instead both encoder schedules' ticks (`EncoderSchedule`: the window's steps at the
//! forecast, or every window in flight), size by size on the default path.
//!
//! Each row is the median over 7 batches of each batch's median tick (the VMs stall a vCPU
//! for 10 to 120 ms several times a second: a median of medians, not a mean).

use std::time::Instant;

use tipguard_lstm_kernel::{EncoderSchedule, Forecaster, KernelPath, ModelFile};

const FEATURES: usize = 6;
const BATCHES: usize = 7;

fn main() {
    if let Err(e) = run() {
        eprintln!("cost_by_size: {e}");
        std::process::exit(2);
    }
}

/// A deterministic uniform source in [-1, 1).
struct Noise(u64);

impl Noise {
    fn next(&mut self) -> f64 {
        self.0 ^= self.0 << 13;
        self.0 ^= self.0 >> 7;
        self.0 ^= self.0 << 17;
        (self.0 >> 11) as f64 / (1u64 << 53) as f64 * 2.0 - 1.0
    }

    /// `rows` x `cols` uniform in +-1/sqrt(hidden), PyTorch's LSTM and Linear initialisation.
    fn matrix(&mut self, rows: usize, cols: usize, hidden: usize) -> serde_json::Value {
        let bound = 1.0 / (hidden as f64).sqrt();
        (0..rows)
            .map(|_| (0..cols).map(|_| self.next() * bound).collect::<Vec<f64>>())
            .collect::<Vec<_>>()
            .into()
    }

    fn vector(&mut self, len: usize, hidden: usize) -> serde_json::Value {
        let bound = 1.0 / (hidden as f64).sqrt();
        (0..len)
            .map(|_| self.next() * bound)
            .collect::<Vec<f64>>()
            .into()
    }
}

/// A model of `hidden` units, `input_len` in, `output_len` out, random weights.
fn model(hidden: usize, input_len: usize, output_len: usize) -> Result<ModelFile, String> {
    let mut noise = Noise(0x9e37_79b9_7f4a_7c15 ^ (hidden as u64 * 1_000 + input_len as u64));
    let gates = 4 * hidden;
    let mut lstm = |input: usize| {
        serde_json::json!({
            "weight_ih": noise.matrix(gates, input, hidden),
            "weight_hh": noise.matrix(gates, hidden, hidden),
            "bias_ih": noise.vector(gates, hidden),
            "bias_hh": noise.vector(gates, hidden),
        })
    };
    let encoder = lstm(FEATURES);
    let decoder = lstm(hidden);
    let dense = serde_json::json!({
        "weight": noise.matrix(FEATURES, hidden, hidden),
        "bias": noise.vector(FEATURES, hidden),
    });
    let doc = serde_json::json!({
        "format": "tipguard-lstm-autoencoder",
        "version": 1,
        "architecture": {
            "features": FEATURES,
            "hidden": hidden,
            "input_len": input_len,
            "output_len": output_len,
        },
        "normalisation": { "mean": vec![0.0; FEATURES], "std": vec![1.0; FEATURES] },
        "encoder": encoder,
        "decoder": decoder,
        "dense": dense,
    });
    ModelFile::from_json_str(&doc.to_string()).map_err(|e| e.to_string())
}

/// Multiply-adds of one tick: push (the new sample's input projection) and forecast.
fn macs(hidden: usize, input_len: usize, output_len: usize) -> usize {
    let gates = 4 * hidden;
    let push = gates * FEATURES;
    let encoder = input_len * gates * hidden;
    let decoder = gates * hidden + output_len * gates * hidden;
    let dense = output_len * FEATURES * hidden;
    push + encoder + decoder + dense
}

/// Median of `BATCHES` batch medians of one tick (ns).
fn tick_ns(forecaster: &mut Forecaster, iterations: usize) -> Result<f64, String> {
    let mut noise = Noise(0x2545_f491_4f6c_dd1d);
    let stream: Vec<f32> = (0..64 * FEATURES).map(|_| noise.next() as f32).collect();
    for sample in stream
        .chunks_exact(FEATURES)
        .cycle()
        .take(forecaster.input_len())
    {
        forecaster.push(sample).map_err(|e| e.to_string())?;
    }
    let mut samples = stream.chunks_exact(FEATURES).cycle();
    let mut sink = 0.0f32;
    let mut medians = Vec::with_capacity(BATCHES);
    let mut ticks = vec![0.0f64; iterations];
    for _ in 0..BATCHES {
        for tick in &mut ticks {
            let start = Instant::now();
            forecaster
                .push(samples.next().unwrap_or_default())
                .map_err(|e| e.to_string())?;
            sink += forecaster.forecast().map_err(|e| e.to_string())?[0];
            *tick = start.elapsed().as_nanos() as f64;
        }
        medians.push(median(&mut ticks));
    }
    if !sink.is_finite() {
        return Err("a forecast was not finite".into());
    }
    Ok(median(&mut medians))
}

fn median(xs: &mut [f64]) -> f64 {
    xs.sort_by(f64::total_cmp);
    xs[xs.len() / 2]
}

fn run() -> Result<(), String> {
    let iterations: usize = std::env::args()
        .nth(1)
        .map_or(Ok(2_000), |s| s.parse())
        .map_err(|e| format!("ITERATIONS: {e}"))?;
    if std::env::args().nth(2).as_deref() == Some("schedules") {
        return schedules(iterations);
    }
    let only: Option<usize> = std::env::args()
        .nth(2)
        .map(|s| s.parse())
        .transpose()
        .map_err(|e| format!("HIDDEN: {e}"))?;
    let cpu = std::fs::read_to_string("/proc/cpuinfo")
        .ok()
        .and_then(|t| {
            t.lines()
                .find(|l| l.starts_with("model name"))
                .and_then(|l| l.split(':').nth(1))
                .map(|s| s.trim().to_owned())
        })
        .unwrap_or_else(|| "unknown CPU".into());
    println!("CPU: {cpu}; {iterations} ticks a batch, median of {BATCHES} batch medians");
    println!();
    println!(
        "| hidden | in | out | path | tick (us) | MACs a tick | GMAC/s | us per encoder step |"
    );
    println!("|---|---|---|---|---|---|---|---|");
    let mut shapes: Vec<(usize, usize, usize)> = Vec::new();
    for hidden in [8, 16, 19, 32, 48, 61, 64, 96, 128] {
        for input_len in [25, 50, 100] {
            shapes.push((hidden, input_len, 5));
        }
    }
    shapes.push((64, 100, 25));
    shapes.retain(|&(hidden, _, _)| only.is_none_or(|h| h == hidden));
    for (hidden, input_len, output_len) in shapes {
        let model = model(hidden, input_len, output_len)?;
        let work = macs(hidden, input_len, output_len);
        for path in KernelPath::ALL.into_iter().filter(|p| p.is_supported()) {
            let mut forecaster = Forecaster::with_path(&model, path).map_err(|e| e.to_string())?;
            forecaster.warm_up().map_err(|e| e.to_string())?;
            let ns = tick_ns(&mut forecaster, iterations)?;
            println!(
                "| {hidden} | {input_len} | {output_len} | {path} | {:.2} | {work} | {:.2} | {:.3} |",
                ns / 1e3,
                work as f64 / ns,
                ns / 1e3 / (input_len + output_len) as f64,
            );
        }
    }
    Ok(())
}

/// Both encoder schedules' ticks, paired size by size on the default path, for the sizes
/// about the schedule's threshold and the large fixture's.
fn schedules(iterations: usize) -> Result<(), String> {
    println!("{iterations} ticks a batch, median of {BATCHES} batch medians; default path");
    println!();
    println!("| hidden | in | out | steps at the forecast (us) | in flight (us) | ratio |");
    println!("|---|---|---|---|---|---|");
    let shapes = [
        (19, 25, 5),
        (32, 100, 5),
        (48, 100, 5),
        (56, 100, 5),
        (61, 50, 5),
        (64, 25, 5),
        (64, 100, 5),
        (64, 100, 25),
        (96, 100, 5),
        (128, 100, 5),
    ];
    for (hidden, input_len, output_len) in shapes {
        let model = model(hidden, input_len, output_len)?;
        let tick = |schedule| -> Result<f64, String> {
            let mut f = Forecaster::with_schedule(&model, KernelPath::detect(), schedule)
                .map_err(|e| e.to_string())?;
            f.warm_up().map_err(|e| e.to_string())?;
            tick_ns(&mut f, iterations)
        };
        let steps = tick(EncoderSchedule::AtForecast)?;
        let flight = tick(EncoderSchedule::InFlight)?;
        println!(
            "| {hidden} | {input_len} | {output_len} | {:.2} | {:.2} | {:.2} |",
            steps / 1e3,
            flight / 1e3,
            flight / steps
        );
    }
    Ok(())
}
