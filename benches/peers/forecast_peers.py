#!/usr/bin/env python3
"""Forecast latency of ONNX Runtime beside tipguard's kernel, on the same weights, in one run.

How to run (from the repository root; packages in benches/peers/requirements.txt):

    /root/pyenv-tg/bin/python benches/peers/forecast_peers.py             # paper + large fixtures
    /root/pyenv-tg/bin/python benches/peers/forecast_peers.py --no-rust   # ONNX Runtime only
    /root/pyenv-tg/bin/python benches/peers/forecast_peers.py models/x.json --runs 50000

Each MODEL is either a golden fixture (lstm_kernel/tests/fixtures/golden_*.json: {"model": ...,
"cases": [...]}) or a plain model file ("format": "tipguard-lstm-autoencoder"). For each one:

 1. the model is written to a temp dir as a plain model file and as an ONNX graph: the ONNX
    `LSTM` operator for encoder and decoder (gates reordered from PyTorch's i,f,g,o to ONNX's
    i,o,f,c; B = concat(bias_ih, bias_hh); seq-major layout 0), `Tile` to repeat the encoder's
    last hidden state output_len times, and MatMul + Add for the dense layer, all float32;
 2. ONNX Runtime's forecast is checked against the fixture's expected forecasts (or, for a plain
    model file, against the float64 numpy reference in scripts/make_golden.py on a random
    window) before anything is timed;
 3. ONNX Runtime is timed single-threaded (intra_op 1, inter_op 1, sequential), batch 1, input
    already normalised, one perf_counter_ns pair around each session.run; beside it, the same
    loop over an Identity graph, which is the floor of a Python session.run call;
 4. `cargo run --release -q -p tipguard-lstm-kernel --example forecast_timing -- <model.json>`
    times tipguard's fast f32 kernel, the f64 reference and the naive baseline; its one JSON
    line is parsed into the same table.

The ONNX Runtime figures include the Python call overhead of session.run (see the Identity row);
the Rust figures do not include any. Both are per forecast, one forecast per call.
"""

from __future__ import annotations

import argparse
import importlib.util
import json
import os
import platform
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import onnx
import onnxruntime as ort
from onnx import TensorProto, helper, numpy_helper

REPO_ROOT = Path(__file__).resolve().parents[2]
FIXTURES = REPO_ROOT / "lstm_kernel" / "tests" / "fixtures"
DEFAULT_MODELS = [FIXTURES / "golden_paper.json", FIXTURES / "golden_large.json"]
# Cargo finds an example as examples/<name>.rs or examples/<name>/main.rs.
RUST_EXAMPLES = [
    REPO_ROOT / "lstm_kernel" / "examples" / "forecast_timing.rs",
    REPO_ROOT / "lstm_kernel" / "examples" / "forecast_timing" / "main.rs",
]
RUST_CMD = [
    "cargo", "run", "--release", "-q", "-p", "tipguard-lstm-kernel",
    "--example", "forecast_timing", "--",
]  # fmt: skip

MODEL_FORMAT = "tipguard-lstm-autoencoder"
# ONNX LSTM gate blocks are i, o, f, c; PyTorch's are i, f, g, o (g is ONNX's c).
TORCH_TO_ONNX_GATES = [0, 3, 1, 2]
OPSET = 17
# ORT 1.x accepts IR versions up to its own; 8 is what opset 17 was released with.
IR_VERSION = 8
# float32 graph against float64 expectations: ~1e-6 is typical, 1e-4 leaves room for the tails.
DEFAULT_TOLERANCE = 1e-4


def load_reference():
    """scripts/make_golden.py's numpy_forward: the single float64 reference in Python."""
    path = REPO_ROOT / "scripts" / "make_golden.py"
    spec = importlib.util.spec_from_file_location("make_golden", path)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)  # imports numpy only; torch is imported lazily there
    return mod.numpy_forward


# ---------------------------------------------------------------------------------------------
# Model and ONNX graph


def read_model(path: Path) -> tuple[dict, list]:
    """(model, cases) from a golden fixture, or (model, []) from a plain model file."""
    doc = json.loads(path.read_text())
    if "model" in doc and "cases" in doc:
        model, cases = doc["model"], doc["cases"]
    elif doc.get("format") == MODEL_FORMAT:
        model, cases = doc, []
    else:
        raise SystemExit(
            f"{path}: neither a golden fixture ({{'model', 'cases'}}) nor a model file "
            f"(format {MODEL_FORMAT!r})"
        )
    if model.get("format") != MODEL_FORMAT or model.get("version") != 1:
        raise SystemExit(
            f"{path}: expected format {MODEL_FORMAT!r} version 1, found "
            f"{model.get('format')!r} version {model.get('version')!r}"
        )
    return model, cases


def onnx_lstm_weights(p: dict, hidden: int, prefix: str) -> list:
    def reorder(a):
        a = np.asarray(a, dtype=np.float32)
        return np.concatenate([a[g * hidden : (g + 1) * hidden] for g in TORCH_TO_ONNX_GATES])

    w = reorder(p["weight_ih"])[None]  # [1, 4H, inputs]
    r = reorder(p["weight_hh"])[None]  # [1, 4H, H]
    b = np.concatenate([reorder(p["bias_ih"]), reorder(p["bias_hh"])])[None]  # [1, 8H]
    return [
        numpy_helper.from_array(w, prefix + "_W"),
        numpy_helper.from_array(r, prefix + "_R"),
        numpy_helper.from_array(b, prefix + "_B"),
    ]


def build_onnx(model: dict) -> onnx.ModelProto:
    """x [input_len, 1, F] normalised -> forecast [output_len, F] normalised, float32."""
    a = model["architecture"]
    feats, hidden = a["features"], a["hidden"]
    input_len, output_len = a["input_len"], a["output_len"]

    inits = onnx_lstm_weights(model["encoder"], hidden, "enc")
    inits += onnx_lstm_weights(model["decoder"], hidden, "dec")
    dense_wt = np.asarray(model["dense"]["weight"], dtype=np.float32).T.copy()  # [H, F]
    inits += [
        numpy_helper.from_array(dense_wt, "dense_Wt"),
        numpy_helper.from_array(np.asarray(model["dense"]["bias"], np.float32), "dense_b"),
        numpy_helper.from_array(np.array([output_len, 1, 1], np.int64), "repeats"),
        numpy_helper.from_array(np.array([1, 2], np.int64), "squeeze_axes"),
    ]
    lstm_attrs = dict(hidden_size=hidden, direction="forward", layout=0)
    nodes = [
        # Y is not needed from the encoder; only Y_h [1, 1, H] (num_directions, batch, H).
        helper.make_node(
            "LSTM", ["x", "enc_W", "enc_R", "enc_B"], ["", "enc_h"], name="encoder", **lstm_attrs
        ),
        # Y_h's leading num_directions axis doubles as the sequence axis: [output_len, 1, H].
        helper.make_node("Tile", ["enc_h", "repeats"], ["dec_in"], name="repeat_h"),
        helper.make_node(
            "LSTM", ["dec_in", "dec_W", "dec_R", "dec_B"], ["dec_y"], name="decoder", **lstm_attrs
        ),
        # dec_y [output_len, num_directions 1, batch 1, H] -> [output_len, H]
        helper.make_node("Squeeze", ["dec_y", "squeeze_axes"], ["dec_h"], name="squeeze"),
        helper.make_node("MatMul", ["dec_h", "dense_Wt"], ["dense_y"], name="dense_matmul"),
        helper.make_node("Add", ["dense_y", "dense_b"], ["forecast"], name="dense_bias"),
    ]
    graph = helper.make_graph(
        nodes,
        "tipguard_lstm_autoencoder",
        [helper.make_tensor_value_info("x", TensorProto.FLOAT, [input_len, 1, feats])],
        [helper.make_tensor_value_info("forecast", TensorProto.FLOAT, [output_len, feats])],
        initializer=inits,
    )
    m = helper.make_model(
        graph,
        opset_imports=[helper.make_opsetid("", OPSET)],
        producer_name="tipguard benches/peers/forecast_peers.py",
    )
    m.ir_version = IR_VERSION
    onnx.checker.check_model(m, full_check=True)
    return m


def build_identity(shape: list) -> onnx.ModelProto:
    graph = helper.make_graph(
        [helper.make_node("Identity", ["x"], ["y"])],
        "identity",
        [helper.make_tensor_value_info("x", TensorProto.FLOAT, shape)],
        [helper.make_tensor_value_info("y", TensorProto.FLOAT, shape)],
    )
    m = helper.make_model(graph, opset_imports=[helper.make_opsetid("", OPSET)])
    m.ir_version = IR_VERSION
    return m


def session(path: Path) -> ort.InferenceSession:
    so = ort.SessionOptions()
    so.intra_op_num_threads = 1
    so.inter_op_num_threads = 1
    so.execution_mode = ort.ExecutionMode.ORT_SEQUENTIAL
    so.graph_optimization_level = ort.GraphOptimizationLevel.ORT_ENABLE_ALL
    return ort.InferenceSession(str(path), so, providers=["CPUExecutionProvider"])


def normalise(model: dict, window_raw) -> np.ndarray:
    mean = np.asarray(model["normalisation"]["mean"], np.float64)
    std = np.asarray(model["normalisation"]["std"], np.float64)
    x = (np.asarray(window_raw, np.float64) - mean) / std
    return x.astype(np.float32)[:, None, :]  # [input_len, batch 1, F]


# ---------------------------------------------------------------------------------------------
# Verification and timing


def verify(sess, model: dict, cases: list, tolerance: float) -> tuple[float, int, str]:
    """Largest |ORT - expected| over all cases; raises SystemExit beyond the tolerance."""
    if cases:
        pairs = [(c["window"], np.asarray(c["forecast"], np.float64)) for c in cases]
        source = "fixture forecasts"
    else:
        numpy_forward = load_reference()
        a = model["architecture"]
        rng = np.random.default_rng(0)
        mean = np.asarray(model["normalisation"]["mean"], np.float64)
        std = np.asarray(model["normalisation"]["std"], np.float64)
        w = mean + std * rng.standard_normal((a["input_len"], a["features"]))
        pairs = [(w, numpy_forward(model, w))]
        source = "numpy float64 reference"
    worst = 0.0
    for window, expected in pairs:
        (got,) = sess.run(["forecast"], {"x": normalise(model, window)})
        if got.shape != expected.shape:
            raise SystemExit(f"ONNX output shape {got.shape}, expected {expected.shape}")
        worst = max(worst, float(np.max(np.abs(got.astype(np.float64) - expected))))
    if not worst <= tolerance:
        raise SystemExit(
            f"ONNX Runtime disagrees with the {source}: max |error| {worst:.3e} > {tolerance:g}; "
            "not timing a wrong graph"
        )
    return worst, len(pairs), source


def time_session(sess, feed: dict, out_name: str, warmup: int, runs: int) -> tuple[float, float]:
    """(median, p99) in nanoseconds of one session.run per sample."""
    run = sess.run
    names = [out_name]
    for _ in range(warmup):
        run(names, feed)
    samples = [0] * runs
    clock = time.perf_counter_ns
    for k in range(runs):
        t0 = clock()
        run(names, feed)
        samples[k] = clock() - t0
    return percentile_ns(samples)


def percentile_ns(samples: list) -> tuple[float, float]:
    s = sorted(samples)
    p99 = s[min(len(s) - 1, int(round(0.99 * (len(s) - 1))))]
    return float(statistics.median(s)), float(p99)


def rust_timing(model_path: Path) -> dict:
    cmd = RUST_CMD + [str(model_path)]
    proc = subprocess.run(cmd, cwd=REPO_ROOT, capture_output=True, text=True)
    if proc.returncode != 0:
        raise SystemExit(
            f"`{' '.join(cmd)}` failed (exit {proc.returncode}):\n{proc.stderr.strip()}\n"
            "rerun with --no-rust to time ONNX Runtime only"
        )
    for line in reversed(proc.stdout.strip().splitlines()):
        try:
            doc = json.loads(line)
        except json.JSONDecodeError:
            continue
        if isinstance(doc, dict) and "fast_median_ns" in doc:
            return doc
    raise SystemExit(f"no JSON timing line in the output of `{' '.join(cmd)}`:\n{proc.stdout}")


# ---------------------------------------------------------------------------------------------


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument(
        "models",
        nargs="*",
        type=Path,
        default=DEFAULT_MODELS,
        help="golden fixtures or model files (default: golden_paper.json golden_large.json)",
    )
    ap.add_argument("--runs", type=int, default=20000, help="timed calls per engine (20000)")
    ap.add_argument("--warmup", type=int, default=1000, help="untimed calls first (1000)")
    ap.add_argument("--tolerance", type=float, default=DEFAULT_TOLERANCE)
    ap.add_argument("--no-rust", action="store_true", help="skip tipguard's forecast_timing")
    ap.add_argument("--keep-dir", type=Path, help="write the model and ONNX files here, kept")
    args = ap.parse_args()

    if not args.no_rust and not any(p.exists() for p in RUST_EXAMPLES):
        print(
            f"tipguard's timing example is missing ({RUST_EXAMPLES[0].relative_to(REPO_ROOT)}), so "
            "the Rust side cannot be timed yet; rerun with --no-rust to time ONNX Runtime only.",
            file=sys.stderr,
        )
        return 2

    print(
        f"# {platform.processor() or platform.machine()}, {os.cpu_count()} cpus, "
        f"python {platform.python_version()}, onnxruntime {ort.__version__}, "
        f"onnx {onnx.__version__}, numpy {np.__version__}; "
        f"{args.runs} runs after {args.warmup} warm-up, 1 thread, batch 1",
        flush=True,
    )
    rows = []
    with tempfile.TemporaryDirectory(prefix="tipguard-peers-") as tmp:
        out_dir = args.keep_dir or Path(tmp)
        out_dir.mkdir(parents=True, exist_ok=True)
        for src in args.models:
            model, cases = read_model(src)
            a = model["architecture"]
            label = src.stem.removeprefix("golden_")
            label += f" (H={a['hidden']} in={a['input_len']} out={a['output_len']})"

            model_path = out_dir / f"{src.stem}.model.json"
            model_path.write_text(json.dumps(model))
            onnx_path = out_dir / f"{src.stem}.onnx"
            onnx.save(build_onnx(model), str(onnx_path))
            ident_path = out_dir / f"{src.stem}.identity.onnx"
            onnx.save(build_identity([a["input_len"], 1, a["features"]]), str(ident_path))

            sess = session(onnx_path)
            err, n, source = verify(sess, model, cases, args.tolerance)
            print(f"# {label}: ONNX Runtime matches the {source} ({n} case{'s' * (n != 1)}), "
                  f"max |error| {err:.2e}", flush=True)  # fmt: skip

            x = normalise(model, cases[0]["window"]) if cases else np.zeros(
                (a["input_len"], 1, a["features"]), np.float32
            )
            med, p99 = time_session(sess, {"x": x}, "forecast", args.warmup, args.runs)
            model_rows = [(label, "onnxruntime", med, p99)]
            med, p99 = time_session(session(ident_path), {"x": x}, "y", args.warmup, args.runs)
            model_rows.append((label, "onnxruntime Identity (call floor)", med, p99))

            fast = None
            if not args.no_rust:
                r = rust_timing(model_path)
                fast = r["fast_median_ns"]
                path = r.get("path", "?")
                model_rows.insert(0, (label, f"tipguard fast ({path})", fast, r.get("fast_p99_ns")))
                model_rows.insert(
                    1, (label, "tipguard reference f64", r.get("reference_median_ns"), None)
                )
                model_rows.insert(2, (label, "tipguard naive", r.get("naive_median_ns"), None))
            rows += [(m, e, med, p99, fast) for m, e, med, p99 in model_rows]

    print_table(rows)
    return 0


def print_table(rows: list) -> None:
    def us(ns):
        return "-" if ns is None else f"{ns / 1000:.2f}"

    def ratio(ns, fast):
        return "n/a" if ns is None or not fast else f"{ns / fast:.1f}x"

    table = [("model", "engine", "median us", "p99 us", "x tipguard fast")]
    table += [(m, e, us(med), us(p99), ratio(med, fast)) for m, e, med, p99, fast in rows]
    widths = [max(len(r[i]) for r in table) for i in range(5)]
    for k, r in enumerate(table):
        cells = [r[0].ljust(widths[0]), r[1].ljust(widths[1])]
        cells += [r[i].rjust(widths[i]) for i in range(2, 5)]
        print("  ".join(cells).rstrip())
        if k == 0:
            print("  ".join("-" * w for w in widths))


if __name__ == "__main__":
    sys.exit(main())
