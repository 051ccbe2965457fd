//! Time of one window's forward and backward pass (the training hot loop), on one thread,
//! for the paper's model: the minimum over repeats, so other load on the machine shows less.
//!
//! `cargo run --release -p tipguard-training --example bptt_timing`

use std::time::Instant;

use tipguard_lstm_kernel::Architecture;
use tipguard_training::Params;
use tipguard_training::bptt::{Transposed, Workspace, backward, forward};
use tipguard_training::rng::SplitMix64;

fn main() {
    let arch = Architecture {
        features: 6,
        hidden: 19,
        input_len: 25,
        output_len: 5,
    };
    let p = Params::<f32>::init(arch, 1);
    let n = 2000;
    let mut rng = SplitMix64::new(2);
    let inputs: Vec<f32> = (0..n * 25 * 6)
        .map(|_| rng.uniform(-2.0, 2.0) as f32)
        .collect();
    let targets: Vec<f32> = (0..n * 5 * 6)
        .map(|_| rng.uniform(-2.0, 2.0) as f32)
        .collect();
    let mut ws = Workspace::new(&p.layout);
    let mut grad = vec![0.0f32; p.layout.len];
    let wt = Transposed::new(&p.layout, &p.values);
    let mut best_fwd = f64::INFINITY;
    let mut best_both = f64::INFINITY;
    for _ in 0..7 {
        let t0 = Instant::now();
        for i in 0..n {
            forward(
                &p.layout,
                &p.values,
                &inputs[i * 150..(i + 1) * 150],
                None,
                &mut ws,
            );
        }
        best_fwd = best_fwd.min(t0.elapsed().as_secs_f64() / n as f64);
        let t0 = Instant::now();
        for i in 0..n {
            forward(
                &p.layout,
                &p.values,
                &inputs[i * 150..(i + 1) * 150],
                None,
                &mut ws,
            );
            backward(
                &p.layout,
                &p.values,
                &targets[i * 30..(i + 1) * 30],
                1e-3,
                None,
                &wt,
                &mut ws,
                &mut grad,
            );
        }
        best_both = best_both.min(t0.elapsed().as_secs_f64() / n as f64);
    }
    println!(
        "paper model (H 19, in 25, out 5): forward {:.2} us, forward + backward {:.2} us per window (min of 7 x {n})",
        best_fwd * 1e6,
        best_both * 1e6
    );
}
