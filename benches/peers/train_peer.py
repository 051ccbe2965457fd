#!/usr/bin/env python3
"""Training side by side: tipguard (Rust, hand-written BPTT) and PyTorch on identical windows.

How to run (from the repository root, after `cargo build --release -p tipguard-cli`; needs
numpy and torch, and scikit-learn for R^2 -- without it a NumPy copy of its formula is used):

    /root/pyenv-tg/bin/python benches/peers/train_peer.py --data DATASET_DIR --epochs 10

What it does:
  1. `tipguard train --export-windows` writes the train/validation/test windows exactly as
     tipguard trains on them (split by trial, normalised with the training split's
     statistics, normal driving only, input/output/step as given) and the initial weights;
  2. `tipguard train` runs for --epochs epochs (patience = epochs, so no early stop) and its
     summary gives seconds per epoch (training pass only) and test R^2;
  3. PyTorch trains the identical architecture (nn.LSTM encoder, repeat, nn.LSTM decoder,
     nn.Linear per step) from the same initial weights on the same windows, same epochs,
     batch size, learning rate (Adam, PyTorch defaults otherwise), on CPU with two threads,
     keeping the epoch with the best validation loss, as tipguard does;
  4. prints seconds per epoch and test R^2 for both, and the R^2 scikit-learn gives for
     tipguard's own model file on the test windows (a check of tipguard's r2_score).

R^2 flattening (as tipguard's): r2_score(y.reshape(-1, 6), p.reshape(-1, 6)), every forecast
step one row, uniform average over the six axes.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import torch
from torch import nn

MAGIC = b"TIPGUARD-WIN-V1\0"


def read_windows(path: Path):
    raw = path.read_bytes()
    assert raw[:16] == MAGIC, f"{path}: not a tipguard windows file"
    input_len, output_len, features = np.frombuffer(raw, "<u4", 3, 16)
    counts = np.frombuffer(raw, "<u8", 3, 28)
    data = np.frombuffer(raw, "<f4", offset=52)
    out, at = {}, 0
    for name, n in zip(("train", "validation", "test"), counts):
        n = int(n)
        k = n * input_len * features
        x = data[at : at + k].reshape(n, input_len, features)
        at += k
        k = n * output_len * features
        y = data[at : at + k].reshape(n, output_len, features)
        at += k
        out[name] = (torch.from_numpy(x.copy()), torch.from_numpy(y.copy()))
    assert at == data.size
    return int(input_len), int(output_len), int(features), out


def r2(y_true: np.ndarray, y_pred: np.ndarray) -> float:
    f = y_true.shape[-1]
    yt, yp = y_true.reshape(-1, f).astype(np.float64), y_pred.reshape(-1, f).astype(np.float64)
    try:
        from sklearn.metrics import r2_score

        return float(r2_score(yt, yp))
    except ImportError:  # scikit-learn's formula (force_finite, uniform average)
        num = ((yt - yp) ** 2).sum(0)
        den = ((yt - yt.mean(0)) ** 2).sum(0)
        s = np.where(den != 0, 1 - num / np.where(den != 0, den, 1), np.where(num == 0, 1.0, 0.0))
        return float(s.mean())


class Autoencoder(nn.Module):
    def __init__(self, features: int, hidden: int, output_len: int, dropout: float):
        super().__init__()
        self.enc = nn.LSTM(features, hidden, batch_first=True)
        self.dec = nn.LSTM(hidden, hidden, batch_first=True)
        self.dense = nn.Linear(hidden, features)
        self.drop = nn.Dropout(dropout)
        self.output_len = output_len

    def forward(self, x):
        _, (h, _) = self.enc(x)
        r = self.drop(h[-1])
        y, _ = self.dec(r[:, None, :].expand(-1, self.output_len, -1))
        return self.dense(self.drop(y))

    def load_model_file(self, m: dict):
        with torch.no_grad():
            for lstm, part in ((self.enc, m["encoder"]), (self.dec, m["decoder"])):
                for k in ("weight_ih", "weight_hh", "bias_ih", "bias_hh"):
                    getattr(lstm, k + "_l0").copy_(torch.tensor(part[k], dtype=torch.float32))
            self.dense.weight.copy_(torch.tensor(m["dense"]["weight"], dtype=torch.float32))
            self.dense.bias.copy_(torch.tensor(m["dense"]["bias"], dtype=torch.float32))


def predict(model: nn.Module, x: torch.Tensor) -> torch.Tensor:
    model.eval()
    with torch.no_grad():
        return torch.cat([model(x[i : i + 4096]) for i in range(0, len(x), 4096)])


def train_torch(args, dims, sets, init: dict):
    input_len, output_len, features = dims
    torch.manual_seed(args.seed)
    torch.set_num_threads(args.threads)
    model = Autoencoder(features, args.hidden, output_len, args.dropout)
    model.load_model_file(init)
    opt = torch.optim.Adam(model.parameters(), lr=args.lr)
    loss_fn = nn.MSELoss()
    xt, yt = sets["train"]
    xv, yv = sets["validation"]
    best, best_state, history = float("inf"), None, []
    for epoch in range(1, args.epochs + 1):
        model.train()
        t0 = time.perf_counter()
        perm = torch.randperm(len(xt))
        total = 0.0
        for i in range(0, len(xt), args.batch_size):
            idx = perm[i : i + args.batch_size]
            opt.zero_grad(set_to_none=True)
            loss = loss_fn(model(xt[idx]), yt[idx])
            loss.backward()
            opt.step()
            total += loss.item() * len(idx)
        secs = time.perf_counter() - t0
        val = float(((predict(model, xv) - yv) ** 2).mean())
        history.append((epoch, total / len(xt), val, secs))
        if val < best:
            best, best_state = val, {k: v.clone() for k, v in model.state_dict().items()}
        print(f"  torch epoch {epoch:3d}  train {total / len(xt):.5f}  val {val:.5f}  {secs:.2f} s", flush=True)
    model.load_state_dict(best_state)
    xs, ys = sets["test"]
    return history, r2(ys.numpy(), predict(model, xs).numpy())


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--data", nargs="+", required=True, help="dataset folders or trial files")
    ap.add_argument("--epochs", type=int, default=10)
    ap.add_argument("--hidden", type=int, default=19)
    ap.add_argument("--input-len", type=int, default=25)
    ap.add_argument("--output-len", type=int, default=5)
    ap.add_argument("--step", type=int, default=10)
    ap.add_argument("--batch-size", type=int, default=16)
    ap.add_argument("--lr", type=float, default=1e-3)
    ap.add_argument("--dropout", type=float, default=0.0)
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--tipguard", default="target/release/tipguard")
    ap.add_argument("--work", type=Path, default=Path("target/train_peer"))
    args = ap.parse_args()

    args.work.mkdir(parents=True, exist_ok=True)
    common = [
        "--data", *args.data, "--hidden", str(args.hidden), "--input-len", str(args.input_len),
        "--output-len", str(args.output_len), "--step", str(args.step),
        "--batch-size", str(args.batch_size), "--lr", str(args.lr), "--dropout", str(args.dropout),
        "--seed", str(args.seed), "--threads", str(args.threads),
    ]  # fmt: skip
    windows = args.work / "windows.bin"
    subprocess.run([args.tipguard, "train", *common, "--out", "unused.json",
                    "--export-windows", str(windows)], check=True)  # fmt: skip
    dims_and_sets = read_windows(windows)
    dims, sets = dims_and_sets[:3], dims_and_sets[3]
    init = json.loads(Path(f"{windows}.init.json").read_text())

    print(f"tipguard: {args.epochs} epochs", flush=True)
    model_path = args.work / "tipguard.json"
    report = args.work / "tipguard_report"
    subprocess.run([args.tipguard, "train", *common, "--out", str(model_path), "--report", str(report),
                    "--epochs", str(args.epochs), "--patience", str(args.epochs), "--quiet"],
                   check=True)  # fmt: skip
    summary = json.loads((report / "summary.json").read_text())
    tg_times = [e["train_seconds"] for e in summary["history"]]
    tg_r2 = summary["test"]["r2"]

    # scikit-learn's R^2 of tipguard's own model on the same test windows (PyTorch forward, f32).
    tg_model = json.loads(model_path.read_text())
    check = Autoencoder(dims[2], args.hidden, dims[1], 0.0)
    check.load_model_file(tg_model)
    xs, ys = sets["test"]
    tg_r2_sklearn = r2(ys.numpy(), predict(check, xs).numpy())

    print(f"pytorch {torch.__version__}: {args.epochs} epochs, {args.threads} threads", flush=True)
    history, torch_r2 = train_torch(args, dims, sets, init)
    torch_times = [h[3] for h in history]

    n = [len(sets[k][0]) for k in ("train", "validation", "test")]
    print()
    print(f"windows train/validation/test: {n[0]} / {n[1]} / {n[2]}; in {dims[0]} out {dims[1]} "
          f"hidden {args.hidden} step {args.step} batch {args.batch_size} lr {args.lr} epochs {args.epochs}")  # fmt: skip
    # On a machine shared with other work the mean is at the mercy of the other load (PyTorch's
    # OpenMP threads suffer most when the cores are oversubscribed): the minimum and the median
    # are printed beside it, and the speed-up is given on each.
    def stats(ts):
        return float(np.min(ts)), float(np.median(ts)), float(np.mean(ts))

    tg, pt = stats(tg_times), stats(torch_times)
    print(f"{'':10s} {'s/epoch min':>12s} {'median':>8s} {'mean':>8s} {'test R^2':>9s}")
    print(f"{'tipguard':10s} {tg[0]:12.3f} {tg[1]:8.3f} {tg[2]:8.3f} {tg_r2:9.4f}   "
          f"(scikit-learn on its model file: {tg_r2_sklearn:.4f})")  # fmt: skip
    print(f"{'pytorch':10s} {pt[0]:12.3f} {pt[1]:8.3f} {pt[2]:8.3f} {torch_r2:9.4f}")
    print(f"speed-up min {pt[0] / tg[0]:.1f}x, median {pt[1] / tg[1]:.1f}x, mean {pt[2] / tg[2]:.1f}x; "
          f"R^2 difference {tg_r2 - torch_r2:+.4f}")  # fmt: skip
    return 0


if __name__ == "__main__":
    sys.exit(main())
