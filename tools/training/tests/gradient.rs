//! The BPTT gradient against central finite differences, in f64, on small models; and the
//! f32 gradient (fast activations) against the f64 one.

use tipguard_lstm_kernel::Architecture;
use tipguard_training::bptt::{Masks, Transposed, Workspace, backward, forward, sum_squared_error};
use tipguard_training::data::{Origin, WindowSet};
use tipguard_training::train::loss_and_gradient;
use tipguard_training::{Layout, Params};
use tipguard_trials::SplitMix64;
use tipguard_trials::WindowSpec;

fn windows(arch: Architecture, n: usize, seed: u64) -> WindowSet {
    let mut rng = SplitMix64::new(seed);
    let f = arch.features;
    let mut g = |k: usize| -> Vec<f32> { (0..k).map(|_| rng.uniform(-2.0, 2.0) as f32).collect() };
    WindowSet {
        spec: WindowSpec {
            input_len: arch.input_len,
            output_len: arch.output_len,
            step: 1,
        },
        features: f,
        inputs: g(n * arch.input_len * f),
        targets: g(n * arch.output_len * f),
        origins: (0..n).map(|i| Origin { trial: 0, start: i }).collect(),
        trials: vec![],
    }
}

/// Initial weights scaled up so the gates reach their saturating tails.
fn params(arch: Architecture, seed: u64) -> Params<f64> {
    let mut p = Params::<f64>::init(arch, seed);
    p.values.iter_mut().for_each(|x| *x *= 2.5);
    p
}

fn max_rel_error(analytic: &[f64], numeric: &[f64]) -> (f64, usize) {
    let scale = numeric.iter().fold(0.0f64, |m, x| m.max(x.abs()));
    analytic
        .iter()
        .zip(numeric)
        .enumerate()
        .map(|(i, (a, n))| ((a - n).abs() / scale, i))
        .fold((0.0, 0), |m, x| if x.0 > m.0 { x } else { m })
}

fn check_against_finite_differences(arch: Architecture) {
    let set = windows(arch, 3, 11);
    let p = params(arch, 5);
    let idx = [0, 1, 2];
    let (_, grad) = loss_and_gradient(&p, &set, &idx);
    let h = 1e-6;
    let numeric: Vec<f64> = (0..p.values.len())
        .map(|k| {
            let mut a = p.clone();
            a.values[k] += h;
            let mut b = p.clone();
            b.values[k] -= h;
            let (la, _) = loss_and_gradient(&a, &set, &idx);
            let (lb, _) = loss_and_gradient(&b, &set, &idx);
            (la - lb) / (2.0 * h)
        })
        .collect();
    let (err, at) = max_rel_error(&grad, &numeric);
    let name = p
        .layout
        .tensors()
        .into_iter()
        .find(|(_, r)| r.contains(&at))
        .map(|(n, _)| n)
        .unwrap_or("?");
    assert!(
        err < 1e-7,
        "{arch:?}: worst relative error {err:.2e} at {at} ({name})"
    );
}

#[test]
fn gradient_matches_finite_differences_on_a_tiny_model() {
    check_against_finite_differences(Architecture {
        features: 6,
        hidden: 3,
        input_len: 4,
        output_len: 2,
    });
}

#[test]
fn gradient_matches_finite_differences_with_odd_sizes() {
    check_against_finite_differences(Architecture {
        features: 2,
        hidden: 5,
        input_len: 7,
        output_len: 3,
    });
}

#[test]
fn gradient_with_dropout_masks_matches_finite_differences() {
    let arch = Architecture {
        features: 3,
        hidden: 4,
        input_len: 5,
        output_len: 3,
    };
    let layout = Layout::new(arch);
    let set = windows(arch, 1, 3);
    let p = params(arch, 9);
    let mut masks = Masks::<f64>::new(&layout);
    masks.redraw(0.3, &mut SplitMix64::new(4));
    assert!(masks.latent.iter().chain(&masks.decoder).any(|&m| m == 0.0));
    let mut ws = Workspace::new(&layout);
    let loss = |v: &[f64], ws: &mut Workspace<f64>| {
        forward(&layout, v, set.input(0), Some(&masks), ws);
        sum_squared_error(ws, set.target(0))
    };
    forward(&layout, &p.values, set.input(0), Some(&masks), &mut ws);
    let mut grad = vec![0.0; layout.len];
    let wt = Transposed::new(&layout, &p.values);
    backward(
        &layout,
        &p.values,
        set.target(0),
        1.0,
        Some(&masks),
        &wt,
        &mut ws,
        &mut grad,
    );
    let h = 1e-6;
    let numeric: Vec<f64> = (0..layout.len)
        .map(|k| {
            let mut a = p.values.clone();
            a[k] += h;
            let mut b = p.values.clone();
            b[k] -= h;
            (loss(&a, &mut ws) - loss(&b, &mut ws)) / (2.0 * h)
        })
        .collect();
    let (err, at) = max_rel_error(&grad, &numeric);
    assert!(err < 1e-7, "worst relative error {err:.2e} at {at}");
}

#[test]
fn f32_gradient_with_fast_activations_is_close_to_f64() {
    let arch = Architecture {
        features: 6,
        hidden: 19,
        input_len: 25,
        output_len: 5,
    };
    let set = windows(arch, 4, 8);
    let p64 = Params::<f64>::init(arch, 2);
    let p32: Params<f32> = p64.cast();
    let idx = [0, 1, 2, 3];
    let (l64, g64) = loss_and_gradient(&p64, &set, &idx);
    let (l32, g32) = loss_and_gradient(&p32, &set, &idx);
    assert!((l64 - l32).abs() / l64 < 1e-4, "{l64} vs {l32}");
    let g32: Vec<f64> = g32.iter().map(|&x| f64::from(x)).collect();
    let (err, at) = max_rel_error(&g32, &g64);
    assert!(err < 1e-3, "worst relative error {err:.2e} at {at}");
}
