//! Time of one window's forward and backward pass (the training hot loop), on one thread,
//! for the paper's model: the minimum over repeats, so other load on the machine shows less.
//!
//! `cargo run --release -p tipguard-training --example bptt_timing [-- HIDDEN INPUT_LEN OUTPUT_LEN]`
//! (default the paper's 19, 25, 5).

use std::time::Instant;

use tipguard_lstm_kernel::Architecture;
use tipguard_training::Params;
use tipguard_training::bptt::{Transposed, Workspace, backward, forward};
use tipguard_trials::SplitMix64;

fn main() {
    let args: Vec<usize> = std::env::args()
        .skip(1)
        .map(|a| {
            a.parse()
                .expect("HIDDEN INPUT_LEN OUTPUT_LEN are whole numbers")
        })
        .collect();
    let arg = |k: usize, default: usize| args.get(k).copied().unwrap_or(default);
    let arch = Architecture {
        features: 6,
        hidden: arg(0, 19),
        input_len: arg(1, 25),
        output_len: arg(2, 5),
    };
    let (l, o) = (
        arch.input_len * arch.features,
        arch.output_len * arch.features,
    );
    let p = Params::<f32>::init(arch, 1);
    let n = 2000;
    let mut rng = SplitMix64::new(2);
    let inputs: Vec<f32> = (0..n * l).map(|_| rng.uniform(-2.0, 2.0) as f32).collect();
    let targets: Vec<f32> = (0..n * o).map(|_| rng.uniform(-2.0, 2.0) as f32).collect();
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
                &inputs[i * l..(i + 1) * l],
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
                &inputs[i * l..(i + 1) * l],
                None,
                &mut ws,
            );
            backward(
                &p.layout,
                &p.values,
                &targets[i * o..(i + 1) * o],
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
        "H {}, in {}, out {}: forward {:.2} us, forward + backward {:.2} us per window (min of 7 x {n}); gradient bits hash {:016x}",
        arch.hidden,
        arch.input_len,
        arch.output_len,
        best_fwd * 1e6,
        best_both * 1e6,
        grad.iter()
            .fold(0xcbf2_9ce4_8422_2325u64, |h, g| (h ^ u64::from(
                g.to_bits()
            ))
            .wrapping_mul(0x0100_0000_01b3))
    );
}
