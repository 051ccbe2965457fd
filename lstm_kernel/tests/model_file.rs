//! The model file: every way a file can be unusable gets its own error naming the key.

mod common;

use tipguard_fileio::testing::{mkfifo, within_20_s};
use tipguard_lstm_kernel::{
    BuildForecasterError, ForecastError, Forecaster, KernelPath, LoadModelError, MODEL_VERSION,
    ModelError, ModelFile, SampleLengthError, reference,
};

fn paper() -> ModelFile {
    common::load("paper").model
}

fn paper_json() -> serde_json::Value {
    serde_json::from_str(&paper().to_json_string()).unwrap()
}

fn parse(v: &serde_json::Value) -> Result<ModelFile, ModelError> {
    ModelFile::from_json_str(&v.to_string())
}

#[test]
fn a_model_round_trips_through_json_sealed() {
    let m = paper();
    let back = ModelFile::from_json_str(&m.to_json_string()).unwrap();
    assert_eq!(
        back.content_sha256.as_deref(),
        Some(m.content_sha256().as_str())
    );
    assert_eq!(
        ModelFile {
            content_sha256: None,
            ..back.clone()
        },
        m
    );
    // Written again, byte for byte the same file.
    assert_eq!(back.to_json_string(), m.to_json_string());
}

/// Issue 30 item 8: the seal is the content's SHA-256; any change of a weight, threshold,
/// size or rate breaks it, and a file without one says so.
#[test]
fn the_seal_holds_for_the_written_file_and_breaks_on_any_change() {
    use tipguard_lstm_kernel::SealError;
    let written = ModelFile::from_json_str(&paper().to_json_string()).unwrap();
    assert_eq!(written.check_seal(), Ok(()));
    assert_eq!(written.content_sha256().len(), 64);
    assert_eq!(paper().check_seal(), Err(SealError::Unsealed));
    let mut changed = written.clone();
    changed.encoder.weight_ih[0][0] += 1e-7;
    assert!(matches!(
        changed.check_seal(),
        Err(SealError::Broken { .. })
    ));
    let mut changed = written.clone();
    changed.imu_rate_hz = Some(200.0);
    assert!(matches!(
        changed.check_seal(),
        Err(SealError::Broken { .. })
    ));
    let mut changed = written;
    changed.architecture.output_len = 1;
    assert!(matches!(
        changed.check_seal(),
        Err(SealError::Broken { .. })
    ));
}

#[test]
fn an_unknown_version_is_named_before_anything_else() {
    let mut v = paper_json();
    v["version"] = serde_json::json!(MODEL_VERSION + 1);
    v["some_future_key"] = serde_json::json!(1);
    assert_eq!(
        parse(&v),
        Err(ModelError::UnsupportedVersion {
            found: MODEL_VERSION + 1,
            supported: MODEL_VERSION
        })
    );
}

#[test]
fn another_format_is_refused() {
    let mut v = paper_json();
    v["format"] = serde_json::json!("onnx");
    assert_eq!(
        parse(&v),
        Err(ModelError::Format {
            found: "onnx".into()
        })
    );
}

#[test]
fn a_missing_key_is_named() {
    let mut v = paper_json();
    v["encoder"].as_object_mut().unwrap().remove("bias_hh");
    match parse(&v) {
        Err(ModelError::Json { message, .. }) => assert!(message.contains("bias_hh"), "{message}"),
        other => panic!("expected a JSON error naming bias_hh, got {other:?}"),
    }
}

#[test]
fn an_unknown_key_is_named() {
    let mut v = paper_json();
    v["dense"]["wieght"] = serde_json::json!([]);
    match parse(&v) {
        Err(ModelError::Json { message, .. }) => assert!(message.contains("wieght"), "{message}"),
        other => panic!("expected a JSON error naming wieght, got {other:?}"),
    }
}

#[test]
fn truncated_json_reports_where() {
    let text = paper().to_json_string();
    match ModelFile::from_json_str(&text[..text.len() / 2]) {
        Err(ModelError::Json { line, .. }) => assert!(line > 1),
        other => panic!("expected a JSON error, got {other:?}"),
    }
}

#[test]
fn a_matrix_with_too_few_rows_names_its_shape() {
    let mut v = paper_json();
    v["encoder"]["weight_hh"].as_array_mut().unwrap().pop();
    assert_eq!(
        parse(&v),
        Err(ModelError::Shape {
            field: "encoder.weight_hh".into(),
            expected: "76 x 19".into(),
            found: "75 x 19".into()
        })
    );
}

#[test]
fn a_short_row_names_the_row() {
    let mut v = paper_json();
    v["decoder"]["weight_ih"][3].as_array_mut().unwrap().pop();
    assert_eq!(
        parse(&v),
        Err(ModelError::Shape {
            field: "decoder.weight_ih[3]".into(),
            expected: "19".into(),
            found: "18".into()
        })
    );
}

#[test]
fn a_wrong_normalisation_length_is_named() {
    let mut v = paper_json();
    v["normalisation"]["mean"]
        .as_array_mut()
        .unwrap()
        .push(serde_json::json!(0.0));
    assert!(
        matches!(parse(&v), Err(ModelError::Shape { field, .. }) if field == "normalisation.mean")
    );
}

#[test]
fn a_non_positive_std_is_named() {
    let mut v = paper_json();
    v["normalisation"]["std"][4] = serde_json::json!(0.0);
    assert_eq!(
        parse(&v),
        Err(ModelError::OutOfRange {
            field: "normalisation.std".to_owned(),
            index: 4,
            value: 0.0,
            allowed: "1e-6 <= x <= 1e6",
        })
    );
}

#[test]
fn a_non_finite_weight_is_named() {
    // JSON cannot hold NaN; a model built in code can.
    let mut m = paper();
    m.dense.weight[2][7] = f64::NAN;
    match m.validate() {
        Err(ModelError::NonFinite {
            field,
            index,
            value,
        }) => {
            assert_eq!((field.as_str(), index), ("dense.weight[2]", 7));
            assert!(value.is_nan());
        }
        other => panic!("expected NonFinite, got {other:?}"),
    }
    assert!(matches!(
        Forecaster::new(&m),
        Err(BuildForecasterError::Model(ModelError::NonFinite { .. }))
    ));
}

#[test]
fn an_overflowing_literal_is_refused() {
    let text = paper()
        .to_json_string()
        .replacen("\"bias\": [", "\"bias\": [1e999, ", 1);
    assert!(matches!(
        ModelFile::from_json_str(&text),
        Err(ModelError::Json { .. })
    ));
}

#[test]
fn architecture_sizes_outside_the_limits_are_refused() {
    for (field, value) in [
        ("hidden", 0),
        ("hidden", 257),
        ("input_len", 0),
        ("output_len", 101),
        ("features", 0),
    ] {
        let mut v = paper_json();
        v["architecture"][field] = serde_json::json!(value);
        match parse(&v) {
            Err(ModelError::Architecture {
                field: f,
                value: got,
                ..
            }) => assert_eq!((f, got), (field, value)),
            other => panic!("{field} = {value}: expected an architecture error, got {other:?}"),
        }
    }
}

#[test]
fn thresholds_are_optional_but_checked_when_present() {
    let mut v = paper_json();
    v["thresholds"] = serde_json::json!({"mse": [0.04, 0.04, 0.04, 0.02, 0.05, 0.04], "mae": [0.25, 0.25, 0.25, 0.25, 0.25, 0.25]});
    assert!(parse(&v).unwrap().thresholds.is_some());
    v["thresholds"]["mae"][1] = serde_json::json!(-0.25);
    assert!(matches!(
        parse(&v),
        Err(ModelError::OutOfRange { field, index: 1, .. }) if field == "thresholds.mae"
    ));
}

#[test]
fn loading_a_missing_file_names_the_path() {
    let err = ModelFile::load("/nonexistent/model.json").unwrap_err();
    assert!(matches!(err, LoadModelError::Read { .. }));
    assert!(err.to_string().contains("/nonexistent/model.json"), "{err}");
}

#[test]
fn loading_a_corrupt_file_names_the_path_and_the_problem() {
    let dir = std::env::temp_dir().join(format!("tipguard-model-test-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join("corrupt.json");
    std::fs::write(
        &path,
        "{\"format\": \"tipguard-lstm-autoencoder\", \"version\": 1, \"architecture\": ",
    )
    .unwrap();
    let err = ModelFile::load(&path).unwrap_err();
    assert!(matches!(
        err,
        LoadModelError::Invalid {
            source: ModelError::Json { .. },
            ..
        }
    ));
    assert!(err.to_string().contains("corrupt.json"), "{err}");
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn every_size_of_the_papers_search_space_runs_and_matches_the_reference() {
    // The golden fixtures pin PyTorch parity at four sizes; here the corners of the search
    // space (4 to 64 units, 10 to 100 in, 1 to 25 out) run against the reference.
    let base = paper();
    for (hidden, input_len, output_len) in [
        (4, 10, 1),
        (64, 100, 25),
        (4, 100, 25),
        (64, 10, 1),
        (33, 50, 10),
    ] {
        let m = resized(&base, hidden, input_len, output_len);
        let window: Vec<f64> = (0..input_len * 6)
            .map(|k| base.normalisation.mean[k % 6] + ((k * 7919) % 13) as f64 * 0.1)
            .collect();
        let expected = reference::forecast(&m, &window).unwrap();
        let window32: Vec<f32> = window.iter().map(|&x| x as f32).collect();
        for path in KernelPath::ALL.into_iter().filter(|p| p.is_supported()) {
            let mut f = Forecaster::with_path(&m, path).unwrap();
            let got = f.forecast_window(&window32).unwrap();
            assert_eq!(got.len(), output_len * 6);
            let err = common::max_abs_diff(got.iter().map(|&x| x as f64), &expected);
            assert!(
                err < 1e-5,
                "H={hidden} in={input_len} out={output_len} {path}: {err:e}"
            );
        }
    }
}

/// A model of another size with deterministic weights taken cyclically from `base`.
fn resized(base: &ModelFile, hidden: usize, input_len: usize, output_len: usize) -> ModelFile {
    let pool: Vec<f64> = base.encoder.weight_hh.iter().flatten().copied().collect();
    let mut k = 0;
    let mut next = |scale: f64| {
        k += 1;
        pool[(k * 31) % pool.len()] * scale
    };
    let mut matrix = |rows: usize, cols: usize| -> Vec<Vec<f64>> {
        (0..rows)
            .map(|_| {
                (0..cols)
                    .map(|_| next((19.0 / hidden as f64).sqrt()))
                    .collect()
            })
            .collect()
    };
    let mut m = base.clone();
    m.architecture.hidden = hidden;
    m.architecture.input_len = input_len;
    m.architecture.output_len = output_len;
    m.encoder.weight_ih = matrix(4 * hidden, 6);
    m.encoder.weight_hh = matrix(4 * hidden, hidden);
    m.encoder.bias_ih = matrix(1, 4 * hidden).remove(0);
    m.encoder.bias_hh = matrix(1, 4 * hidden).remove(0);
    m.decoder.weight_ih = matrix(4 * hidden, hidden);
    m.decoder.weight_hh = matrix(4 * hidden, hidden);
    m.decoder.bias_ih = matrix(1, 4 * hidden).remove(0);
    m.decoder.bias_hh = matrix(1, 4 * hidden).remove(0);
    m.dense.weight = matrix(6, hidden);
    m.validate().unwrap();
    m
}

#[test]
fn a_forecast_is_refused_until_the_window_is_full() {
    let mut f = Forecaster::new(&paper()).unwrap();
    let sample = [0.0, 0.0, 9.81, 0.0, 0.0, 0.0];
    for have in 0..25 {
        assert_eq!(
            f.forecast().unwrap_err(),
            ForecastError::WindowFilling { have, need: 25 }
        );
        f.push(&sample).unwrap();
    }
    assert!(f.forecast().is_ok());
    f.reset();
    assert_eq!(
        f.forecast().unwrap_err(),
        ForecastError::WindowFilling { have: 0, need: 25 }
    );
}

#[test]
fn a_non_finite_sample_blocks_forecasts_until_it_has_slid_out() {
    let mut f = Forecaster::new(&paper()).unwrap();
    let good = [0.1, -0.2, 9.8, 0.01, 0.0, -0.01];
    for _ in 0..25 {
        f.push(&good).unwrap();
    }
    let before = f.forecast().unwrap().to_vec();
    for bad in [f32::NAN, f32::INFINITY, f32::NEG_INFINITY] {
        let mut s = good;
        s[3] = bad;
        f.push(&s).unwrap();
        for clean_in in (1..=25).rev() {
            assert_eq!(
                f.forecast().unwrap_err(),
                ForecastError::NonFiniteInWindow { clean_in }
            );
            f.push(&good).unwrap();
        }
        // The window is all `good` again: the same forecast as before, bit for bit.
        assert_eq!(f.forecast().unwrap(), &before[..]);
    }
}

#[test]
fn a_non_finite_value_in_a_whole_window_is_refused() {
    let mut f = Forecaster::new(&paper()).unwrap();
    let mut window = vec![0.5f32; 25 * 6];
    window[6 * 10 + 2] = f32::NAN;
    assert_eq!(
        f.forecast_window(&window).unwrap_err(),
        ForecastError::NonFiniteInWindow { clean_in: 11 }
    );
}

#[test]
fn wrong_lengths_are_errors_not_panics() {
    let m = paper();
    let mut f = Forecaster::new(&m).unwrap();
    assert_eq!(
        f.push(&[1.0; 5]),
        Err(SampleLengthError {
            expected: 6,
            found: 5
        })
    );
    assert_eq!(
        f.forecast_window(&[0.0; 10]).unwrap_err(),
        ForecastError::WindowLength {
            expected: 150,
            found: 10
        }
    );
    assert!(reference::forecast(&m, &[0.0; 3]).is_err());
    let mut out = [0.0; 6];
    assert!(f.normalise(&[1.0; 7], &mut out).is_err());
}

#[test]
fn normalise_uses_the_models_mean_and_std() {
    let m = paper();
    let f = Forecaster::new(&m).unwrap();
    let raw: Vec<f32> = (0..6)
        .map(|k| (m.normalisation.mean[k] + 2.0 * m.normalisation.std[k]) as f32)
        .collect();
    let mut out = [0.0; 6];
    f.normalise(&raw, &mut out).unwrap();
    for v in out {
        assert!((v - 2.0).abs() < 1e-5, "{out:?}");
    }
}

/// Red team, issue 12 item 6: a std of 1e300 became 0 in f32 (1/std) and blinded the learned
/// detector; 1e-300 made every normalised sample infinite and alarmed from the first tick.
#[test]
fn regression_std_outside_the_f32_meaningful_range_is_refused() {
    for bad in [1e300, 1e-300, 1e7, 1e-7] {
        let mut v = paper_json();
        v["normalisation"]["std"][2] = serde_json::json!(bad);
        match parse(&v) {
            Err(ModelError::OutOfRange {
                field,
                index,
                value,
                ..
            }) => assert_eq!(
                (field.as_str(), index, value),
                ("normalisation.std", 2, bad)
            ),
            other => panic!("std {bad}: expected OutOfRange, got {other:?}"),
        }
    }
    let error = {
        let mut v = paper_json();
        v["normalisation"]["std"][2] = serde_json::json!(1e300);
        parse(&v).unwrap_err().to_string()
    };
    assert_eq!(
        error,
        "`normalisation.std[2]` is 1e300, allowed 1e-6 <= x <= 1e6"
    );
}

/// Every other number of the model: weights and biases overflow f32 beyond 3.4e38 and
/// saturate every gate long before; a mean beyond 1e6 raw units or a threshold outside
/// [1e-6, 1e6] makes the residual ratios meaningless.
#[test]
fn regression_every_number_is_range_checked_naming_its_key() {
    // (JSON pointer, bad value, key named, index named)
    let cases = [
        ("/encoder/weight_ih/3/1", 1e300, "encoder.weight_ih[3]", 1),
        ("/decoder/weight_hh/0/0", -1e5, "decoder.weight_hh[0]", 0),
        ("/encoder/bias_hh/5", 1e39, "encoder.bias_hh", 5),
        ("/dense/bias/1", 2e4, "dense.bias", 1),
        ("/normalisation/mean/0", -1e7, "normalisation.mean", 0),
        ("/thresholds/mse/3", 1e-300, "thresholds.mse", 3),
        ("/thresholds/mae/4", 1e300, "thresholds.mae", 4),
    ];
    for (what, bad, key, at) in cases {
        let mut v = paper_json();
        v["thresholds"] = serde_json::json!({"mse": [0.04, 0.04, 0.04, 0.02, 0.05, 0.04], "mae": [0.25, 0.25, 0.25, 0.25, 0.25, 0.25]});
        *v.pointer_mut(what).unwrap() = serde_json::json!(bad);
        match parse(&v) {
            Err(ModelError::OutOfRange {
                field,
                index,
                value,
                ..
            }) => assert_eq!((field.as_str(), index, value), (key, at, bad), "{what}"),
            other => panic!("{what}: expected OutOfRange, got {other:?}"),
        }
    }
}

/// A weight that decayed to a subnormal or zero is harmless (it converts to a tiny f32 or 0
/// and contributes nothing): such trained files still load.
#[test]
fn tiny_and_zero_weights_still_load() {
    let mut v = paper_json();
    v["encoder"]["weight_ih"][0][0] = serde_json::json!(1e-300);
    v["dense"]["weight"][0][0] = serde_json::json!(0.0);
    parse(&v).unwrap();
}

/// Red team, issue 12 item 8: a FIFO as the model hung for ever, and /dev/zero grew until out
/// of memory. Anything but a regular file is refused, naming the path.
#[test]
fn regression_a_fifo_or_device_as_the_model_is_refused_without_hanging() {
    let dir = std::env::temp_dir().join(format!("tipguard-model-fifo-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let fifo = dir.join("model.json");
    mkfifo(&fifo);
    let error = within_20_s("fifo", {
        let fifo = fifo.clone();
        move || ModelFile::load(&fifo)
    })
    .unwrap_err();
    assert_eq!(
        error.to_string(),
        format!(
            "cannot read model file: {} is a FIFO, not a regular file",
            fifo.display()
        )
    );
    let error = within_20_s("/dev/zero", || ModelFile::load("/dev/zero")).unwrap_err();
    assert!(
        error
            .to_string()
            .contains("/dev/zero is a character device"),
        "{error}"
    );
    std::fs::remove_dir_all(&dir).ok();
}

/// The model cap is 64 MiB (the largest allowed architecture is about 15 MB of JSON).
#[test]
fn a_model_over_the_size_cap_is_refused() {
    let dir = std::env::temp_dir().join(format!("tipguard-model-cap-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join("huge.json");
    std::fs::File::create(&path)
        .unwrap()
        .set_len((64 << 20) + 1)
        .unwrap();
    let error = ModelFile::load(&path).unwrap_err();
    assert!(
        error
            .to_string()
            .contains("is larger than the 67108864-byte cap"),
        "{error}"
    );
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn the_imu_rate_a_model_was_trained_at_reads_back_and_an_impossible_one_is_named() {
    let mut m = paper();
    assert_eq!(m.imu_rate_hz, None, "the fixture predates the key");
    m.imu_rate_hz = Some(100.0);
    let back = ModelFile::from_json_str(&m.to_json_string()).unwrap();
    assert_eq!(back.imu_rate_hz, Some(100.0));
    for bad in [0.0, -100.0, 2.0e6] {
        let mut v = paper_json();
        v["imu_rate_hz"] = serde_json::json!(bad);
        assert_eq!(
            parse(&v),
            Err(ModelError::OutOfRange {
                field: "imu_rate_hz".into(),
                index: 0,
                value: bad,
                allowed: "0.1 <= x <= 1e6",
            }),
            "{bad}"
        );
    }
}

#[test]
fn a_null_imu_rate_is_refused_rather_than_read_as_not_stated() {
    let mut v = paper_json();
    v["imu_rate_hz"] = serde_json::Value::Null;
    assert!(
        matches!(parse(&v), Err(ModelError::Json { .. })),
        "{:?}",
        parse(&v)
    );
    // Absent is "not stated": accepted.
    let mut v = paper_json();
    v.as_object_mut().unwrap().remove("imu_rate_hz");
    assert_eq!(parse(&v).unwrap().imu_rate_hz, None);
}
