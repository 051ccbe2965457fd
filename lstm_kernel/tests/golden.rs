//! Every forward pass against PyTorch's float64 outputs (the golden fixtures).

mod common;

use tipguard_lstm_kernel::baseline::NaiveForecaster;
use tipguard_lstm_kernel::{
    EncoderSchedule, FixedForecaster, ForecastError, Forecaster, KernelPath, ModelFile,
    SampleLengthError, reference,
};

/// The fast kernel's stated accuracy, normalised units: f32 weights and arithmetic plus the
/// fast activations, over 10 to 100 encoder steps. Measured maxima: 3.0e-6 (the 64-unit
/// model), 2.6e-6 (the paper's), on every path; the paper's thresholds are 0.02 and up.
const FAST_TOLERANCE: f64 = 1e-5;

fn supported_paths() -> Vec<KernelPath> {
    KernelPath::ALL
        .into_iter()
        .filter(|p| p.is_supported())
        .collect()
}

fn as_f32(v: &[f64]) -> Vec<f32> {
    v.iter().map(|&x| x as f32).collect()
}

#[test]
fn the_reference_matches_pytorch_to_1e_9() {
    for g in common::all() {
        for (k, case) in g.cases.iter().enumerate() {
            let got = reference::forecast(&g.model, &case.window).unwrap();
            let err = common::max_abs_diff(got, &case.forecast);
            assert!(err <= 1e-9, "{} case {k}: max error {err:e}", g.name);
        }
    }
}

#[test]
fn the_fast_kernel_matches_pytorch_on_every_path() {
    for g in common::all() {
        for path in supported_paths() {
            let mut f = Forecaster::with_path(&g.model, path).unwrap();
            assert_eq!(f.path(), path);
            let mut worst = 0.0f64;
            for (k, case) in g.cases.iter().enumerate() {
                let got = f.forecast_window(&as_f32(&case.window)).unwrap();
                let err = common::max_abs_diff(got.iter().map(|&x| x as f64), &case.forecast);
                assert!(
                    err <= FAST_TOLERANCE,
                    "{} {path} case {k}: max error {err:e}",
                    g.name
                );
                worst = worst.max(err);
            }
            eprintln!("{} on {path}: max error against PyTorch {worst:e}", g.name);
        }
    }
}

#[test]
fn pushing_samples_one_by_one_gives_the_same_forecast_as_the_whole_window() {
    for g in common::all() {
        for path in supported_paths() {
            let mut streamed = Forecaster::with_path(&g.model, path).unwrap();
            let mut batched = Forecaster::with_path(&g.model, path).unwrap();
            let features = g.model.architecture.features;
            // Stream all cases back to back: later windows slide over earlier samples, so
            // the ring wraps many times.
            let stream: Vec<f32> = g.cases.iter().flat_map(|c| as_f32(&c.window)).collect();
            let input = features * g.model.architecture.input_len;
            for (n, sample) in stream.chunks_exact(features).enumerate() {
                streamed.push(sample).unwrap();
                let end = (n + 1) * features;
                if end < input {
                    continue;
                }
                let a = streamed.forecast().unwrap().to_vec();
                let b = batched.forecast_window(&stream[end - input..end]).unwrap();
                let err = a
                    .iter()
                    .zip(b)
                    .map(|(x, y)| (x - y).abs())
                    .fold(0.0f32, f32::max);
                // Same arithmetic except the projection's summation order (faer vs the
                // column-accumulating kernel).
                assert!(err <= 2e-6, "{} {path} at sample {n}: {err:e}", g.name);
            }
        }
    }
}

/// Every window in flight (the encoder advanced at each push) forecasts what running the
/// window's steps at the forecast does, on every fixture and path: PyTorch's forecasts when
/// each case's window is pushed sample by sample, and the other schedule's, within the two
/// summation orders, at every push of a stream that holds a non-finite sample, a reset and a
/// `forecast_window` (after which the flight refills); the same refusals at the same pushes.
#[test]
fn every_window_in_flight_forecasts_what_the_steps_at_the_forecast_do() {
    for g in common::all() {
        let a = g.model.architecture;
        for path in supported_paths() {
            let build = |schedule| Forecaster::with_schedule(&g.model, path, schedule).unwrap();
            let (mut flight, mut steps) = (
                build(EncoderSchedule::InFlight),
                build(EncoderSchedule::AtForecast),
            );
            assert_eq!(flight.schedule(), EncoderSchedule::InFlight);
            for (k, case) in g.cases.iter().enumerate() {
                flight.reset();
                for sample in as_f32(&case.window).chunks_exact(a.features) {
                    flight.push(sample).unwrap();
                }
                let got = flight.forecast().unwrap();
                let err = common::max_abs_diff(got.iter().map(|&x| x as f64), &case.forecast);
                assert!(
                    err <= FAST_TOLERANCE,
                    "{} {path} case {k}: max error {err:e} against PyTorch",
                    g.name
                );
            }
            flight.reset();
            let mut stream: Vec<f32> = g.cases.iter().flat_map(|c| as_f32(&c.window)).collect();
            let n = stream.len() / a.features;
            let bad = n / 3;
            stream[bad * a.features + 1] = f32::NAN;
            let (reset_at, window_at) = (n / 2, 2 * n / 3);
            let mut compared = 0;
            for (i, sample) in stream.chunks_exact(a.features).enumerate() {
                if i == reset_at {
                    flight.reset();
                    steps.reset();
                }
                flight.push(sample).unwrap();
                steps.push(sample).unwrap();
                if i == window_at {
                    // Another window than the stream's: the pushes after it slide over it,
                    // and the windows in flight, started on the stream, must not be used.
                    let other = as_f32(&g.cases[0].window);
                    let x = flight.forecast_window(&other).unwrap().to_vec();
                    let y = steps.forecast_window(&other).unwrap();
                    assert_eq!(x, y, "{} {path}: forecast_window runs the steps", g.name);
                }
                match (flight.forecast(), steps.forecast()) {
                    (Ok(x), Ok(y)) => {
                        let err = x
                            .iter()
                            .zip(y)
                            .map(|(p, q)| (p - q).abs())
                            .fold(0.0f32, f32::max);
                        assert!(err <= 2e-6, "{} {path} at push {i}: {err:e}", g.name);
                        compared += 1;
                    }
                    (Err(x), Err(y)) => assert_eq!(x, y, "{} {path} at push {i}", g.name),
                    (x, y) => panic!(
                        "{} {path} at push {i}: in flight {:?}, at the forecast {:?}",
                        g.name,
                        x.map(|_| ()),
                        y.map(|_| ())
                    ),
                }
            }
            let refused = matches!(
                Forecaster::with_schedule(&g.model, path, EncoderSchedule::InFlight)
                    .unwrap()
                    .forecast(),
                Err(ForecastError::WindowFilling { .. })
            );
            assert!(refused, "{} {path}: an empty window is refused", g.name);
            assert!(compared > 0, "{} {path}: some forecasts compared", g.name);
        }
    }
}

/// The schedule follows the model's size: in flight from 56 units, the measured threshold
/// (`benches/runs/2026-12-25-amd-epyc-zen5-schedules.md`); of the shipped models only the
/// 61-unit `tuned_borealtc` runs in flight, so the paper's models keep their forecasts to
/// the bit.
#[test]
fn the_schedule_is_chosen_by_the_models_size() {
    assert_eq!(EncoderSchedule::for_hidden(55), EncoderSchedule::AtForecast);
    assert_eq!(EncoderSchedule::for_hidden(56), EncoderSchedule::InFlight);
    for g in common::all() {
        let expected = if g.name == "large" {
            EncoderSchedule::InFlight
        } else {
            EncoderSchedule::AtForecast
        };
        let f = Forecaster::new(&g.model).unwrap();
        assert_eq!(f.schedule(), expected, "the {} fixture", g.name);
    }
    let models = concat!(env!("CARGO_MANIFEST_DIR"), "/../models");
    for (file, expected) in [
        ("paper_sim.json", EncoderSchedule::AtForecast),
        ("paper_borealtc.json", EncoderSchedule::AtForecast),
        ("tuned_sim.json", EncoderSchedule::AtForecast),
        ("tuned_borealtc.json", EncoderSchedule::InFlight),
    ] {
        let model = ModelFile::load(format!("{models}/{file}")).unwrap();
        let f = Forecaster::new(&model).unwrap();
        assert_eq!(f.schedule(), expected, "models/{file}");
    }
}

/// The fixed-width forecaster is the same kernel: its forecasts and normalised samples equal
/// the plain one's bit for bit, and a model of another width is refused at construction.
#[test]
fn the_fixed_width_forecaster_is_the_same_kernel_and_refuses_another_width() {
    let g = common::load("paper");
    assert_eq!(g.model.architecture.features, 6);
    let mut plain = Forecaster::new(&g.model).unwrap();
    let mut fixed = FixedForecaster::<6>::new(Forecaster::new(&g.model).unwrap()).unwrap();
    let stream: Vec<f32> = g.cases.iter().flat_map(|c| as_f32(&c.window)).collect();
    for sample in stream.chunks_exact(6) {
        let sample: &[f32; 6] = sample.try_into().unwrap();
        let (mut a, mut b) = ([0.0f32; 6], [0.0f32; 6]);
        plain.normalise(sample, &mut a).unwrap();
        fixed.normalise(sample, &mut b);
        assert_eq!(a, b);
        plain.push(sample).unwrap();
        fixed.push(sample);
        match (plain.forecast(), fixed.forecast()) {
            (Ok(a), Ok(b)) => assert_eq!(a, b),
            (Err(a), Err(b)) => assert_eq!(a, b),
            (a, b) => panic!("plain {a:?}, fixed {b:?}"),
        }
    }
    let refused = FixedForecaster::<5>::new(Forecaster::new(&g.model).unwrap()).unwrap_err();
    assert_eq!(
        refused,
        SampleLengthError {
            expected: 6,
            found: 5
        }
    );
}

#[test]
fn the_naive_baseline_matches_pytorch() {
    for g in common::all() {
        let mut naive = NaiveForecaster::new(&g.model);
        for (k, case) in g.cases.iter().enumerate() {
            let got = naive.forecast_window(&as_f32(&case.window)).unwrap();
            let err = common::max_abs_diff(got.iter().map(|&x| x as f64), &case.forecast);
            assert!(
                err <= FAST_TOLERANCE,
                "{} case {k}: max error {err:e}",
                g.name
            );
        }
    }
}

#[test]
fn the_widest_supported_path_is_chosen_by_default() {
    let g = common::load("paper");
    let f = Forecaster::new(&g.model).unwrap();
    assert_eq!(f.path(), KernelPath::detect());
    assert_eq!(Some(&f.path()), supported_paths().first());
}
