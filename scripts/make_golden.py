#!/usr/bin/env python3
"""Golden fixtures for the LSTM autoencoder forecaster (lstm_kernel/tests/fixtures/golden_*.json).

How to run (from the repository root, with the packages in benches/peers/requirements.txt):

    /root/pyenv-tg/bin/python scripts/make_golden.py          # writes the four fixtures
    /root/pyenv-tg/bin/python scripts/make_golden.py --check  # fails if a fixture would change

Why the fixtures are committed: CI has no PyTorch, so the Rust tests compare the f64 reference
and the f32 kernel against these files, not against a live PyTorch. Rerun this script only when
the model format or the cases change, and commit the script and the fixtures together.

What it does, for each size ("paper" F=6 H=19 in=25 out=5, "large" H=64 in=100 out=25,
"tiny" H=4 in=10 out=1, "odd" H=7 in=13 out=3):
  * draws weights uniform(-2/sqrt(H), 2/sqrt(H)) -- PyTorch's nn.LSTM init scaled up 2x, so the
    gates reach the saturating tails of sigmoid/tanh instead of staying near-linear -- and
    rounds them to float32, so the Rust f32 kernel sees exactly the weights PyTorch used;
  * draws an IMU-like per-axis normalisation (accel mean ~ [0.1, -0.2, 9.81], gyro mean ~ 0;
    std 0.5..2 m/s^2 for accel, 0.05..0.5 rad/s for gyro), also float32;
  * draws raw windows (float32 values): plain noise around the mean, spikes and steps of 4..6
    std, a wide-noise window, and one sitting exactly on the mean (normalised input 0);
  * computes the forecast with PyTorch nn.LSTM / nn.Linear in float64, and asserts that the
    float64 numpy re-implementation below (`numpy_forward`) agrees to 1e-12.

Also, for the training crate (tools/training/tests/fixtures):
  * grad_<name>.json -- a gradient fixture: a model ("tiny" H=3 in=4 out=2, "odd" H=7 in=9 out=3;
    identity normalisation; small, so the committed files stay small), a few normalised input windows and targets, and PyTorch
    autograd's loss (MSE over every value) and its gradient with respect to every tensor, in
    float64. The Rust BPTT must match it (tools/training/tests/pytorch_gradient.rs).
  * r2_sklearn.json -- scikit-learn's r2_score on a few matrices (a constant column included),
    if scikit-learn is installed; skipped with a notice otherwise.

Output format: {"model": <model file, format "tipguard-lstm-autoencoder" v1>, "cases":
[{"window": input_len x F raw floats, "forecast": output_len x F floats, normalised units}]}.
Weights, normalisation and windows are float32 values written as the shortest decimal of their
exact float64 widening (e.g. 0.10000000149011612, not 0.1): parsed as f64 (the model file's
`Vec<f64>`, the f64 reference) they are exactly the values PyTorch used, and `as f32` gives back
the same float32 for the f32 kernel; the script asserts both. The shortest float32 decimal ("0.1")
would be ~2x smaller but parse, as f64, to a different number (~1e-8 relative), which would cap
the reference-vs-PyTorch agreement near 1e-7 instead of ~1e-15.
Forecasts are Python's repr of the float64 result (round-trips exactly).

Determinism: seeded numpy generators, torch single-threaded in float64, a fixed writer; rerunning
gives the same bytes on the same machine (`--check`). A different BLAS/CPU may change the last
bit or two of a forecast, far below any tolerance the Rust tests use.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from pathlib import Path

import numpy as np

REPO_ROOT = Path(__file__).resolve().parents[1]
FIXTURE_DIR = REPO_ROOT / "lstm_kernel" / "tests" / "fixtures"

MODEL_FORMAT = "tipguard-lstm-autoencoder"
MODEL_VERSION = 1
FEATURES = 6  # accel x, y, z (m/s^2), gyro x, y, z (rad/s)

# name -> (hidden, input_len, output_len, number of cases, seed)
SIZES = {
    "paper": (19, 25, 5, 6, 20240805),
    "large": (64, 100, 25, 3, 20240806),
    "tiny": (4, 10, 1, 6, 20240807),
    "odd": (7, 13, 3, 6, 20240808),
}

# Weight scale relative to PyTorch's default uniform(-1/sqrt(H), 1/sqrt(H)).
WEIGHT_SCALE = 2.0
# numpy must agree with torch to this absolute error (both float64).
SELF_CHECK_TOL = 1e-12
# Keep the biggest fixture reviewable and cheap to load in tests.
MAX_FIXTURE_BYTES = 1_500_000

# IMU-like normalisation: level rover at rest reads +9.81 m/s^2 on z.
ACCEL_MEAN_MPS2 = np.array([0.1, -0.2, 9.81])
ACCEL_MEAN_NOISE_MPS2 = 0.3
GYRO_MEAN_NOISE_RADPS = 0.02
ACCEL_STD_RANGE_MPS2 = (0.5, 2.0)
GYRO_STD_RANGE_RADPS = (0.05, 0.5)


def f32(a) -> np.ndarray:
    """Round to float32-representable values, kept as float64."""
    return np.asarray(a, dtype=np.float64).astype(np.float32).astype(np.float64)


# ---------------------------------------------------------------------------------------------
# Model drawing


def draw_lstm(rng: np.random.Generator, inputs: int, hidden: int) -> dict:
    bound = WEIGHT_SCALE / math.sqrt(hidden)

    def u(*shape):
        return f32(rng.uniform(-bound, bound, size=shape))

    return {
        "weight_ih": u(4 * hidden, inputs),
        "weight_hh": u(4 * hidden, hidden),
        "bias_ih": u(4 * hidden),
        "bias_hh": u(4 * hidden),
    }


def draw_model(rng: np.random.Generator, hidden: int, input_len: int, output_len: int) -> dict:
    mean = np.concatenate(
        [
            ACCEL_MEAN_MPS2 + rng.normal(0.0, ACCEL_MEAN_NOISE_MPS2, 3),
            rng.normal(0.0, GYRO_MEAN_NOISE_RADPS, 3),
        ]
    )
    std = np.concatenate(
        [rng.uniform(*ACCEL_STD_RANGE_MPS2, 3), rng.uniform(*GYRO_STD_RANGE_RADPS, 3)]
    )
    # nn.Linear's default init bound is 1/sqrt(in_features); scaled like the LSTMs.
    dense_bound = WEIGHT_SCALE / math.sqrt(hidden)
    return {
        "format": MODEL_FORMAT,
        "version": MODEL_VERSION,
        "architecture": {
            "features": FEATURES,
            "hidden": hidden,
            "input_len": input_len,
            "output_len": output_len,
        },
        "normalisation": {"mean": f32(mean), "std": f32(std)},
        "encoder": draw_lstm(rng, FEATURES, hidden),
        "decoder": draw_lstm(rng, hidden, hidden),
        "dense": {
            "weight": f32(rng.uniform(-dense_bound, dense_bound, (FEATURES, hidden))),
            "bias": f32(rng.uniform(-dense_bound, dense_bound, FEATURES)),
        },
    }


def draw_windows(rng: np.random.Generator, model: dict, count: int) -> list[np.ndarray]:
    """Raw windows, float32 values. The kinds cycle so every fixture gets the first `count`."""
    input_len = model["architecture"]["input_len"]
    mean = model["normalisation"]["mean"]
    std = model["normalisation"]["std"]

    def noise(scale=1.0):
        return mean + scale * std * rng.standard_normal((input_len, FEATURES))

    def nominal():
        return noise()

    def spikes():
        # A few isolated samples 4..6 std out (a spoke hitting a rock), random sign and axis.
        w = noise()
        for _ in range(max(2, input_len // 8)):
            t, a = rng.integers(input_len), rng.integers(FEATURES)
            w[t, a] = mean[a] + rng.choice([-1.0, 1.0]) * rng.uniform(4.0, 6.0) * std[a]
        return w

    def step():
        # A sustained excursion over the last third on all axes (an abrupt pitch or slip).
        w = noise()
        start = input_len - max(1, input_len // 3)
        signs = rng.choice([-1.0, 1.0], FEATURES)
        w[start:] += signs * rng.uniform(4.0, 6.0, FEATURES) * std
        return w

    def wide():
        return noise(3.0)

    def at_mean():
        return np.tile(mean, (input_len, 1))

    def ramp():
        # Drift from -5 to +5 std (a slow roll through the whole range).
        ramp = np.linspace(-5.0, 5.0, input_len)[:, None]
        return noise(0.3) + ramp * std * rng.choice([-1.0, 1.0], FEATURES)

    kinds = [nominal, spikes, step, wide, at_mean, ramp]
    return [f32(kinds[i % len(kinds)]()) for i in range(count)]


# ---------------------------------------------------------------------------------------------
# Forward passes


def sigmoid(z: np.ndarray) -> np.ndarray:
    # exp of a large positive argument overflows harmlessly to inf, giving 0; no warnings wanted.
    with np.errstate(over="ignore"):
        return 1.0 / (1.0 + np.exp(-z))


def lstm_step(p: dict, x: np.ndarray, h: np.ndarray, c: np.ndarray):
    """One nn.LSTM step; gate order i, f, g, o as in PyTorch's weight_ih_l0 rows."""
    hidden = h.shape[0]
    z = p["weight_ih"] @ x + p["bias_ih"] + p["weight_hh"] @ h + p["bias_hh"]
    i = sigmoid(z[0:hidden])
    f = sigmoid(z[hidden : 2 * hidden])
    g = np.tanh(z[2 * hidden : 3 * hidden])
    o = sigmoid(z[3 * hidden : 4 * hidden])
    c = f * c + i * g
    h = o * np.tanh(c)
    return h, c, z


def numpy_forward(model: dict, window_raw: np.ndarray, preacts: list | None = None) -> np.ndarray:
    """Float64 forecast (output_len x F, normalised units) of a raw window (input_len x F).

    `model` holds numpy arrays (or nested lists) in the model-file layout. If `preacts` is a
    list, every gate pre-activation vector is appended to it (for the tail statistics).
    """
    arch = model["architecture"]
    hidden, output_len = arch["hidden"], arch["output_len"]
    enc = {k: np.asarray(v, dtype=np.float64) for k, v in model["encoder"].items()}
    dec = {k: np.asarray(v, dtype=np.float64) for k, v in model["decoder"].items()}
    dense_w = np.asarray(model["dense"]["weight"], dtype=np.float64)
    dense_b = np.asarray(model["dense"]["bias"], dtype=np.float64)
    mean = np.asarray(model["normalisation"]["mean"], dtype=np.float64)
    std = np.asarray(model["normalisation"]["std"], dtype=np.float64)

    x = (np.asarray(window_raw, dtype=np.float64) - mean) / std
    h, c = np.zeros(hidden), np.zeros(hidden)
    for t in range(x.shape[0]):
        h, c, z = lstm_step(enc, x[t], h, c)
        if preacts is not None:
            preacts.append(z)
    h_enc = h
    h, c = np.zeros(hidden), np.zeros(hidden)
    out = np.empty((output_len, dense_w.shape[0]))
    for t in range(output_len):
        h, c, z = lstm_step(dec, h_enc, h, c)
        if preacts is not None:
            preacts.append(z)
        out[t] = dense_w @ h + dense_b
    return out


def torch_forward(model: dict, windows: list[np.ndarray]) -> list[np.ndarray]:
    import torch
    from torch import nn

    torch.set_num_threads(1)
    torch.use_deterministic_algorithms(True)
    arch = model["architecture"]
    feats, hidden, output_len = arch["features"], arch["hidden"], arch["output_len"]

    def lstm(inputs: int, p: dict) -> nn.LSTM:
        m = nn.LSTM(inputs, hidden, num_layers=1, batch_first=True).double()
        with torch.no_grad():
            for name in ("weight_ih", "weight_hh", "bias_ih", "bias_hh"):
                getattr(m, name + "_l0").copy_(torch.from_numpy(p[name]))
        return m

    enc = lstm(feats, model["encoder"])
    dec = lstm(hidden, model["decoder"])
    dense = nn.Linear(hidden, feats).double()
    with torch.no_grad():
        dense.weight.copy_(torch.from_numpy(model["dense"]["weight"]))
        dense.bias.copy_(torch.from_numpy(model["dense"]["bias"]))

    mean = model["normalisation"]["mean"]
    std = model["normalisation"]["std"]
    out = []
    with torch.no_grad():
        for w in windows:
            x = torch.from_numpy((w - mean) / std)[None]  # (1, input_len, F)
            _, (h_n, _) = enc(x)  # zero initial state
            h_last = h_n[-1]  # (1, H)
            dec_in = h_last[:, None, :].repeat(1, output_len, 1)  # (1, output_len, H)
            y, _ = dec(dec_in)
            out.append(dense(y)[0].numpy().astype(np.float64))
    return out


# ---------------------------------------------------------------------------------------------
# Writing


def fmt_f32(v: float) -> str:
    """A float32 value as the shortest decimal of its float64 widening: exact under both an f64
    parse and serde_json's f32 parse (f64 parse, then `as f32`)."""
    v = float(v)
    assert float(np.float32(v)) == v, f"{v!r} is not float32-representable"
    s = repr(v)
    assert float(s) == v and np.float32(float(s)) == np.float32(v), (v, s)
    return s


def fmt_f64(v: float) -> str:
    s = repr(float(v))
    assert math.isfinite(float(v)) and float(s) == float(v)
    return s


def vec(a, fmt) -> str:
    return "[" + ",".join(fmt(x) for x in np.asarray(a).ravel()) + "]"


def mat(a, fmt, indent: str) -> str:
    """A list of rows, one row per line, so diffs of regenerated fixtures stay readable."""
    rows = [indent + "  " + vec(r, fmt) for r in np.asarray(a)]
    return "[\n" + ",\n".join(rows) + "\n" + indent + "]"


def lstm_json(p: dict, indent: str) -> str:
    inner = indent + "  "
    return (
        "{\n"
        f'{inner}"weight_ih": {mat(p["weight_ih"], fmt_f32, inner)},\n'
        f'{inner}"weight_hh": {mat(p["weight_hh"], fmt_f32, inner)},\n'
        f'{inner}"bias_ih": {vec(p["bias_ih"], fmt_f32)},\n'
        f'{inner}"bias_hh": {vec(p["bias_hh"], fmt_f32)}\n'
        f"{indent}}}"
    )


def model_json(m: dict, indent: str = "") -> str:
    i1 = indent + "  "
    i2 = i1 + "  "
    a = m["architecture"]
    arch = ", ".join(f'"{k}": {a[k]}' for k in ("features", "hidden", "input_len", "output_len"))
    return (
        "{\n"
        f'{i1}"format": {json.dumps(m["format"])},\n'
        f'{i1}"version": {m["version"]},\n'
        f'{i1}"architecture": {{{arch}}},\n'
        f'{i1}"normalisation": {{"mean": {vec(m["normalisation"]["mean"], fmt_f32)}, '
        f'"std": {vec(m["normalisation"]["std"], fmt_f32)}}},\n'
        f'{i1}"encoder": {lstm_json(m["encoder"], i1)},\n'
        f'{i1}"decoder": {lstm_json(m["decoder"], i1)},\n'
        f'{i1}"dense": {{\n'
        f'{i2}"weight": {mat(m["dense"]["weight"], fmt_f32, i2)},\n'
        f'{i2}"bias": {vec(m["dense"]["bias"], fmt_f32)}\n'
        f"{i1}}}\n"
        f"{indent}}}"
    )


def fixture_json(model: dict, windows: list, forecasts: list) -> str:
    cases = []
    for w, y in zip(windows, forecasts):
        cases.append(
            "    {\n"
            f'      "window": {mat(w, fmt_f32, "      ")},\n'
            f'      "forecast": {mat(y, fmt_f64, "      ")}\n'
            "    }"
        )
    return (
        "{\n"
        f'  "model": {model_json(model, "  ")},\n'
        '  "cases": [\n' + ",\n".join(cases) + "\n  ]\n"
        "}\n"
    )


def check_round_trip(text: str, model: dict, windows: list, forecasts: list) -> None:
    """The written JSON parses back to exactly the arrays the forecasts were computed from."""
    back = json.loads(text)
    assert set(back) == {"model", "cases"}
    m = back["model"]
    assert list(m) == [
        "format",
        "version",
        "architecture",
        "normalisation",
        "encoder",
        "decoder",
        "dense",
    ]
    for part in ("encoder", "decoder", "dense", "normalisation"):
        for k, v in model[part].items():
            assert np.array_equal(np.array(m[part][k], np.float64), v), (part, k)
    assert m["architecture"] == model["architecture"]
    for case, w, y in zip(back["cases"], windows, forecasts):
        assert np.array_equal(np.array(case["window"], np.float64), w)
        assert np.array_equal(np.array(case["forecast"]), y)


# ---------------------------------------------------------------------------------------------


def build(name: str) -> tuple[str, str]:
    hidden, input_len, output_len, count, seed = SIZES[name]
    rng = np.random.default_rng(seed)
    model = draw_model(rng, hidden, input_len, output_len)
    windows = draw_windows(rng, model, count)
    forecasts = torch_forward(model, windows)

    preacts: list = []
    worst = 0.0
    for w, y in zip(windows, forecasts):
        ref = numpy_forward(model, w, preacts)
        worst = max(worst, float(np.max(np.abs(ref - y))))
    assert worst <= SELF_CHECK_TOL, f"{name}: numpy vs torch differ by {worst:.3e}"

    text = fixture_json(model, windows, forecasts)
    check_round_trip(text, model, windows, forecasts)
    assert len(text.encode()) <= MAX_FIXTURE_BYTES, f"{name}: {len(text)} bytes"

    z = np.abs(np.concatenate(preacts))
    summary = (
        f"{name:5s} H={hidden:<3d} in={input_len:<3d} out={output_len:<2d} cases={count} "
        f"numpy-vs-torch={worst:.1e} |preact| max={z.max():5.1f} "
        f">4: {np.mean(z > 4) * 100:4.1f}%  >8: {np.mean(z > 8) * 100:4.1f}%  "
        f"{len(text.encode()) / 1024:7.1f} KiB"
    )
    return text, summary


# ---------------------------------------------------------------------------------------------
# Training fixtures

GRAD_DIR = REPO_ROOT / "tools" / "training" / "tests" / "fixtures"
# name -> (hidden, input_len, output_len, windows, seed)
GRAD_SIZES = {
    "tiny": (3, 4, 2, 3, 20240901),
    "odd": (7, 9, 3, 2, 20240902),
}


def torch_loss_and_grad(model: dict, inputs: np.ndarray, targets: np.ndarray):
    """MSE over every value of the batch and its gradient, PyTorch autograd in float64."""
    import torch
    from torch import nn

    torch.set_num_threads(1)
    torch.use_deterministic_algorithms(True)
    arch = model["architecture"]
    feats, hidden, output_len = arch["features"], arch["hidden"], arch["output_len"]

    def lstm(n_in: int, p: dict) -> nn.LSTM:
        m = nn.LSTM(n_in, hidden, num_layers=1, batch_first=True).double()
        with torch.no_grad():
            for name in ("weight_ih", "weight_hh", "bias_ih", "bias_hh"):
                getattr(m, name + "_l0").copy_(torch.from_numpy(p[name]))
        return m

    enc = lstm(feats, model["encoder"])
    dec = lstm(hidden, model["decoder"])
    dense = nn.Linear(hidden, feats).double()
    with torch.no_grad():
        dense.weight.copy_(torch.from_numpy(model["dense"]["weight"]))
        dense.bias.copy_(torch.from_numpy(model["dense"]["bias"]))
    x = torch.from_numpy(inputs)
    _, (h_n, _) = enc(x)
    y, _ = dec(h_n[-1][:, None, :].repeat(1, output_len, 1))
    loss = ((dense(y) - torch.from_numpy(targets)) ** 2).mean()
    loss.backward()

    def g(m, name):
        return getattr(m, name).grad.numpy().astype(np.float64)

    grads = {
        part: {k: g(m, k + "_l0") for k in ("weight_ih", "weight_hh", "bias_ih", "bias_hh")}
        for part, m in (("encoder", enc), ("decoder", dec))
    }
    grads["dense"] = {"weight": g(dense, "weight"), "bias": g(dense, "bias")}
    return float(loss.item()), grads


def build_grad(name: str) -> tuple[str, str]:
    hidden, input_len, output_len, count, seed = GRAD_SIZES[name]
    rng = np.random.default_rng(seed)
    model = draw_model(rng, hidden, input_len, output_len)
    model["normalisation"] = {"mean": np.zeros(FEATURES), "std": np.ones(FEATURES)}
    inputs = f32(1.5 * rng.standard_normal((count, input_len, FEATURES)))
    targets = f32(rng.standard_normal((count, output_len, FEATURES)))
    loss, grads = torch_loss_and_grad(model, inputs, targets)

    def tensors(part: dict, indent: str) -> str:
        inner = indent + "  "
        items = []
        for k, v in part.items():
            items.append(f'{inner}"{k}": ' + (mat(v, fmt_f64, inner) if v.ndim == 2 else vec(v, fmt_f64)))
        return "{\n" + ",\n".join(items) + "\n" + indent + "}"

    cases = ",\n".join(
        "    {\n"
        f'      "input": {mat(x, fmt_f32, "      ")},\n'
        f'      "target": {mat(t, fmt_f32, "      ")}\n'
        "    }"
        for x, t in zip(inputs, targets)
    )
    grad_json = ",\n".join(f'    "{part}": {tensors(grads[part], "    ")}' for part in ("encoder", "decoder", "dense"))
    text = (
        "{\n"
        f'  "model": {model_json(model, "  ")},\n'
        f'  "windows": [\n{cases}\n  ],\n'
        f'  "loss": {fmt_f64(loss)},\n'
        f'  "grad": {{\n{grad_json}\n  }}\n'
        "}\n"
    )
    back = json.loads(text)
    assert back["loss"] == loss
    for part in ("encoder", "decoder", "dense"):
        for k, v in grads[part].items():
            assert np.array_equal(np.array(back["grad"][part][k]), v), (part, k)
    summary = (
        f"grad_{name:5s} H={hidden:<3d} in={input_len:<3d} out={output_len:<2d} windows={count} "
        f"loss={loss:.4f} {len(text.encode()) / 1024:7.1f} KiB"
    )
    return text, summary


def build_r2() -> tuple[str, str] | None:
    try:
        from sklearn.metrics import r2_score
    except ImportError:
        return None
    rng = np.random.default_rng(20240903)
    cases = []
    for rows, cols, noise in ((50, 6, 0.3), (7, 3, 1.0), (30, 4, 0.05)):
        y = f32(rng.standard_normal((rows, cols)) * rng.uniform(0.5, 3.0, cols))
        p = f32(y + noise * rng.standard_normal((rows, cols)))
        if cols == 4:
            y[:, 2] = f32(np.full(rows, 0.5))  # constant column, predicted badly: scores 0
            p[:, 3] = y[:, 3]  # predicted exactly: scores 1
        cases.append(
            {
                "y_true": y,
                "y_pred": p,
                "uniform": float(r2_score(y, p)),
                "raw": [float(v) for v in r2_score(y, p, multioutput="raw_values")],
            }
        )
    body = ",\n".join(
        "    {\n"
        f'      "y_true": {mat(c["y_true"], fmt_f32, "      ")},\n'
        f'      "y_pred": {mat(c["y_pred"], fmt_f32, "      ")},\n'
        f'      "uniform_average": {fmt_f64(c["uniform"])},\n'
        f'      "raw_values": {vec(c["raw"], fmt_f64)}\n'
        "    }"
        for c in cases
    )
    import sklearn

    text = "{\n" + f'  "sklearn": {json.dumps(sklearn.__version__)},\n' + f'  "cases": [\n{body}\n  ]\n' + "}\n"
    return text, f"r2_sklearn cases={len(cases)} (scikit-learn {sklearn.__version__})"


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument(
        "--check",
        action="store_true",
        help="do not write; exit 1 if any fixture differs from what would be written",
    )
    ap.add_argument("--out-dir", type=Path, default=FIXTURE_DIR)
    args = ap.parse_args()

    args.out_dir.mkdir(parents=True, exist_ok=True)
    stale = []
    for name in SIZES:
        text, summary = build(name)
        path = args.out_dir / f"golden_{name}.json"
        if args.check:
            same = path.exists() and path.read_text() == text
            if not same:
                stale.append(path)
            print(("ok     " if same else "STALE  ") + summary)
        else:
            path.write_text(text)
            print("wrote  " + summary + f"  -> {path.relative_to(REPO_ROOT)}")
    GRAD_DIR.mkdir(parents=True, exist_ok=True)
    training = [(f"grad_{n}.json", lambda n=n: build_grad(n)) for n in GRAD_SIZES]
    training.append(("r2_sklearn.json", build_r2))
    for file_name, make in training:
        built = make()
        path = GRAD_DIR / file_name
        if built is None:
            print(f"skip   {file_name}: scikit-learn is not installed")
            continue
        text, summary = built
        if args.check:
            same = path.exists() and path.read_text() == text
            if not same:
                stale.append(path)
            print(("ok     " if same else "STALE  ") + summary)
        else:
            path.write_text(text)
            print("wrote  " + summary + f"  -> {path.relative_to(REPO_ROOT)}")
    if stale:
        print("stale fixtures: " + ", ".join(str(p) for p in stale), file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
