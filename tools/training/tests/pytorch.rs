//! Against PyTorch and scikit-learn, through the fixtures `scripts/make_golden.py` writes:
//! the BPTT gradient equals autograd's, and R^2 equals `sklearn.metrics.r2_score`.

use std::path::PathBuf;

use serde::Deserialize;
use tipguard_lstm_kernel::{ModelFile, Normalisation};
use tipguard_training::Params;
use tipguard_training::data::{Origin, WindowSet};
use tipguard_training::metrics::r2_score;
use tipguard_training::train::loss_and_gradient;
use tipguard_trials::WindowSpec;

fn fixture(name: &str) -> String {
    let p = PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("tests/fixtures")
        .join(name);
    std::fs::read_to_string(&p).unwrap_or_else(|e| panic!("{}: {e}", p.display()))
}

#[derive(Deserialize)]
struct GradFixture {
    model: serde_json::Value,
    windows: Vec<GradWindow>,
    loss: f64,
    grad: serde_json::Value,
}

#[derive(Deserialize)]
struct GradWindow {
    input: Vec<Vec<f32>>,
    target: Vec<Vec<f32>>,
}

fn check_gradient(name: &str) {
    let fx: GradFixture = serde_json::from_str(&fixture(name)).unwrap();
    let model = ModelFile::from_json_str(&fx.model.to_string()).unwrap();
    let a = model.architecture;
    let set = WindowSet {
        spec: WindowSpec {
            input_len: a.input_len,
            output_len: a.output_len,
            step: 1,
        },
        features: a.features,
        inputs: fx.windows.iter().flat_map(|w| w.input.concat()).collect(),
        targets: fx.windows.iter().flat_map(|w| w.target.concat()).collect(),
        origins: (0..fx.windows.len())
            .map(|i| Origin { trial: 0, start: i })
            .collect(),
        trials: vec![],
    };
    let params = Params::<f64>::from_model(&model);
    let idx: Vec<usize> = (0..set.len()).collect();
    let (loss, grad) = loss_and_gradient(&params, &set, &idx);
    assert!(
        (loss - fx.loss).abs() <= 1e-12 * fx.loss,
        "{name}: loss {loss} vs PyTorch {}",
        fx.loss
    );

    // The gradient in the training layout, turned into PyTorch's layout by the same code
    // that writes model files: tensor by tensor against autograd.
    let g = Params {
        layout: params.layout.clone(),
        values: grad,
    }
    .to_model(Normalisation {
        mean: vec![0.0; a.features],
        std: vec![1.0; a.features],
    });
    let ours = serde_json::to_value(&g).unwrap();
    let mut worst = 0.0f64;
    let mut count = 0;
    for part in ["encoder", "decoder", "dense"] {
        let tensors = fx.grad[part].as_object().unwrap();
        for (k, theirs) in tensors {
            let flat = |v: &serde_json::Value| -> Vec<f64> {
                match v {
                    serde_json::Value::Array(xs) => xs.iter().flat_map(flat_one).collect(),
                    _ => panic!("not an array"),
                }
            };
            fn flat_one(v: &serde_json::Value) -> Vec<f64> {
                match v {
                    serde_json::Value::Array(xs) => {
                        xs.iter().map(|x| x.as_f64().unwrap()).collect()
                    }
                    x => vec![x.as_f64().unwrap()],
                }
            }
            let a = flat(&ours[part][k]);
            let b = flat(theirs);
            assert_eq!(a.len(), b.len(), "{name}: {part}.{k} size");
            for (x, y) in a.iter().zip(&b) {
                worst = worst.max((x - y).abs() / (1.0 + y.abs()));
                count += 1;
            }
        }
    }
    assert_eq!(count, params.layout.len);
    assert!(
        worst < 1e-12,
        "{name}: worst difference from autograd {worst:.2e}"
    );
}

#[test]
fn gradient_matches_pytorch_autograd_on_the_tiny_model() {
    check_gradient("grad_tiny.json");
}

#[test]
fn gradient_matches_pytorch_autograd_on_the_odd_sized_model() {
    check_gradient("grad_odd.json");
}

#[derive(Deserialize)]
struct R2Fixture {
    cases: Vec<R2Case>,
}

#[derive(Deserialize)]
struct R2Case {
    y_true: Vec<Vec<f32>>,
    y_pred: Vec<Vec<f32>>,
    uniform_average: f64,
    raw_values: Vec<f64>,
}

#[test]
fn r2_matches_scikit_learn_including_constant_columns() {
    let fx: R2Fixture = serde_json::from_str(&fixture("r2_sklearn.json")).unwrap();
    for (i, c) in fx.cases.iter().enumerate() {
        let cols = c.y_true[0].len();
        let r = r2_score(&c.y_true.concat(), &c.y_pred.concat(), cols);
        assert!(
            (r.overall - c.uniform_average).abs() < 1e-12,
            "case {i}: {} vs {}",
            r.overall,
            c.uniform_average
        );
        for (a, b) in r.per_axis.iter().zip(&c.raw_values) {
            assert!((a - b).abs() < 1e-12, "case {i}: {a} vs {b}");
        }
    }
}
