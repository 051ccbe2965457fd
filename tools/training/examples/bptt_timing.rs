//! Time of one window's forward and backward pass (the training hot loop), on one thread,
//! for the paper's model: the minimum over repeats, so other load on the machine shows less.
//! Each repeat times the window-at-a-time pass (`bptt`) and then the batched one
//! (`batched`, [`LANES`] windows a pass) on the same windows, so the two are compared within
//! seconds of each other; both gradients' bits are hashed (they must be equal).
//!
//! `cargo run --release -p tipguard-training --example bptt_timing [-- HIDDEN INPUT_LEN OUTPUT_LEN]`
//! (default the paper's 19, 25, 5).

use std::time::Instant;

use tipguard_lstm_kernel::Architecture;
use tipguard_training::Params;
use tipguard_training::batched::{self, BatchWorkspace, LANES};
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
    let (mut best_bfwd, mut best_bboth) = (f64::INFINITY, f64::INFINITY);
    let mut bws = BatchWorkspace::new(&p.layout);
    let mut bgrad = vec![0.0f32; p.layout.len];
    let ins: Vec<&[f32]> = inputs.chunks_exact(l).collect();
    let tgs: Vec<&[f32]> = targets.chunks_exact(o).collect();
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
        let t0 = Instant::now();
        for chunk in ins.chunks(LANES) {
            batched::forward(&p.layout, &p.values, chunk, None, &mut bws);
        }
        best_bfwd = best_bfwd.min(t0.elapsed().as_secs_f64() / n as f64);
        let t0 = Instant::now();
        let mut sse = 0.0;
        for (chunk, tg) in ins.chunks(LANES).zip(tgs.chunks(LANES)) {
            batched::forward(&p.layout, &p.values, chunk, None, &mut bws);
            batched::backward(
                &p.layout, &p.values, tg, 1e-3, None, &wt, &mut bws, &mut bgrad, &mut sse,
            );
        }
        best_bboth = best_bboth.min(t0.elapsed().as_secs_f64() / n as f64);
    }
    let hash = |grad: &[f32]| {
        grad.iter().fold(0xcbf2_9ce4_8422_2325u64, |h, g| {
            (h ^ u64::from(g.to_bits())).wrapping_mul(0x0100_0000_01b3)
        })
    };
    println!(
        "H {}, in {}, out {}: forward {:.2} us, forward + backward {:.2} us per window (min of 7 x {n}); gradient bits hash {:016x}",
        arch.hidden,
        arch.input_len,
        arch.output_len,
        best_fwd * 1e6,
        best_both * 1e6,
        hash(&grad),
    );
    println!(
        "batched ({LANES} windows a pass): forward {:.2} us ({:.2}x), forward + backward {:.2} us ({:.2}x) per window; gradient bits hash {:016x}",
        best_bfwd * 1e6,
        best_fwd / best_bfwd,
        best_bboth * 1e6,
        best_both / best_bboth,
        hash(&bgrad),
    );
}
