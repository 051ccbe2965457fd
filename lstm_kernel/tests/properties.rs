//! Properties over random models and windows: the fast kernel agrees with the reference on
//! every path, and the sliding window equals the whole window.

use proptest::prelude::*;
use tipguard_lstm_kernel::{
    Architecture, DenseWeights, Forecaster, KernelPath, LstmWeights, MODEL_FORMAT, MODEL_VERSION,
    ModelFile, Normalisation, reference,
};

/// A model with weights uniform in +-`scale` / sqrt(H), drawn from `seed` (xorshift).
fn model(hidden: usize, input_len: usize, output_len: usize, scale: f64, seed: u64) -> ModelFile {
    let mut state = seed | 1;
    let mut uniform = move || {
        state ^= state << 13;
        state ^= state >> 7;
        state ^= state << 17;
        (state >> 11) as f64 / (1u64 << 53) as f64 * 2.0 - 1.0
    };
    let w = scale / (hidden as f64).sqrt();
    // f32-representable weights, so the f32 kernel and the f64 reference see the same model.
    let mut matrix = |rows: usize, cols: usize| -> Vec<Vec<f64>> {
        (0..rows)
            .map(|_| (0..cols).map(|_| (uniform() * w) as f32 as f64).collect())
            .collect()
    };
    let mut lstm = |input: usize| LstmWeights {
        weight_ih: matrix(4 * hidden, input),
        weight_hh: matrix(4 * hidden, hidden),
        bias_ih: matrix(1, 4 * hidden).remove(0),
        bias_hh: matrix(1, 4 * hidden).remove(0),
    };
    let encoder = lstm(6);
    let decoder = lstm(hidden);
    let dense = DenseWeights {
        weight: matrix(6, hidden),
        bias: matrix(1, 6).remove(0),
    };
    ModelFile {
        format: MODEL_FORMAT.into(),
        version: MODEL_VERSION,
        architecture: Architecture {
            features: 6,
            hidden,
            input_len,
            output_len,
        },
        normalisation: Normalisation {
            mean: vec![0.1, -0.2, 9.81, 0.0, 0.01, -0.01],
            std: vec![0.5, 0.7, 1.2, 0.1, 0.2, 0.3],
        },
        encoder,
        decoder,
        dense,
        thresholds: None,
        imu_rate_hz: None,
        content_sha256: None,
    }
}

fn arb_case() -> impl Strategy<Value = (ModelFile, Vec<f32>)> {
    (
        1usize..=40,
        1usize..=40,
        1usize..=12,
        0.5f64..4.0,
        any::<u64>(),
    )
        .prop_flat_map(|(h, i, o, scale, seed)| {
            let m = model(h, i, o, scale, seed);
            // Raw windows around the mean, up to +-8 standard deviations: the gates saturate.
            let window = proptest::collection::vec(-8.0f32..8.0, i * 6).prop_map(move |z| {
                z.iter()
                    .enumerate()
                    .map(|(k, z)| {
                        [0.1, -0.2, 9.81, 0.0, 0.01, -0.01][k % 6]
                            + z * [0.5, 0.7, 1.2, 0.1, 0.2, 0.3][k % 6]
                    })
                    .collect::<Vec<f32>>()
            });
            (Just(m), window)
        })
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(64))]

    #[test]
    fn the_fast_kernel_agrees_with_the_reference_on_every_path((m, window) in arb_case()) {
        let w64: Vec<f64> = window.iter().map(|&x| x as f64).collect();
        let expected = reference::forecast(&m, &w64).unwrap();
        for path in KernelPath::ALL.into_iter().filter(|p| p.is_supported()) {
            let mut f = Forecaster::with_path(&m, path).unwrap();
            let got = f.forecast_window(&window).unwrap();
            for (g, e) in got.iter().zip(&expected) {
                // f32 weights and arithmetic, fast activations, dense outputs up to ~|bias| +
                // H * w: 1e-5 relative to the output's scale.
                prop_assert!((*g as f64 - e).abs() <= 1e-5 * (1.0 + e.abs()) * 4.0, "{path}: {g} vs {e}");
            }
        }
    }

    #[test]
    fn sliding_one_sample_at_a_time_equals_the_whole_window((m, window) in arb_case(), extra in 0usize..30) {
        let a = m.architecture;
        let mut f = Forecaster::new(&m).unwrap();
        let mut g = Forecaster::new(&m).unwrap();
        // The stream: the window, then `extra` more samples (the ring wraps).
        let stream: Vec<f32> = window.iter().copied().chain(window.iter().copied()).take((a.input_len + extra) * 6).collect();
        for s in stream.chunks_exact(6) {
            f.push(s).unwrap();
        }
        let n = stream.len();
        let whole = g.forecast_window(&stream[n - a.input_len * 6..]).unwrap().to_vec();
        let slid = f.forecast().unwrap();
        for (x, y) in slid.iter().zip(&whole) {
            prop_assert!((x - y).abs() <= 1e-5 * (1.0 + y.abs()), "{x} vs {y}");
        }
    }

    #[test]
    fn forecasts_are_deterministic((m, window) in arb_case()) {
        let mut f = Forecaster::new(&m).unwrap();
        let first = f.forecast_window(&window).unwrap().to_vec();
        let mut g = f.clone();
        prop_assert_eq!(&first[..], f.forecast_window(&window).unwrap());
        prop_assert_eq!(&first[..], g.forecast_window(&window).unwrap());
    }
}
