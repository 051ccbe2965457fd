"""Issue 31 item 5: a recurrent head on the stop window's labels, training split only.

Sessions 20 to 22 found that neither a linear head on the tick's readings and the IMU window
nor nearest neighbours on 2 s IMU windows saves a tipping run at a threshold that spares the
upright ones. The question left: does a recurrent head, reading each run from its start (the
whole approach and the contact's first tenths of a second), do better?

Input: the CSV that `stop_labels --imu --dump PATH` writes (every sample of the closed loop's
training runs, `closed_loop_train_dataset`: its label from the frozen stop window, whether a
stop there saves, whether the window is open, and the features). The head reads, per sample,
the tick's six readings and the six raw IMU axes (12 inputs, standardised on the runs it is
fitted on), through a one-layer LSTM of H units and a linear output: a logit per sample,
causal. It is fitted on every labelled sample (binary cross-entropy, the two classes weighted
equally, Adam on mini-batches of 64 pieces: each run cut into pieces of 10 s, each with the
3 s before it as context that the loss does not count) and scores each run whole, from its
start. It is judged the way `stop_labels` judges its heads:
a latched stop at the first sample whose score passes the highest score of any upright run
in the fitted set (no false alarm on them by construction), a tipping run saved when that
sample lies in a saving range with the window open. Left out per dynamic family: fitted
without the family, judged on it at the others' threshold.

    python scripts/recurrent_head.py DUMP.csv [--hidden H] [--epochs E] [--seed S] [--threads T]

Needs numpy and torch (CPU). Nothing here is held out; it chooses nothing.
"""
import argparse
import csv
import time

import numpy as np
import torch

BASE = ["tilt_margin", "tilt_margin_rate", "stability_margin", "stability_load", "residual_ratio", "gyro_norm"]
AXES = ["accel_x", "accel_y", "accel_z", "gyro_x", "gyro_y", "gyro_z"]
FAMILIES = ["boulder_cross_slope", "crater_rim_drop", "ridge_crest", "rock_strike_descent", "slip_cross_slope"]


def load(path):
    """Runs as dicts of arrays, in file order."""
    with open(path) as f:
        reader = csv.reader(f)
        header = next(reader)
        col = {name: k for k, name in enumerate(header)}
        inputs = [col[b] for b in BASE] + [col[f"{a}_now"] for a in AXES]
        runs = {}
        for row in reader:
            r = runs.setdefault(row[0], {"name": row[0], "family": row[1], "tips": row[2] == "1", "rows": []})
            r["rows"].append(row)
    out = []
    for r in runs.values():
        rows = r.pop("rows")
        r["t"] = np.array([float(x[col["t"]]) for x in rows])
        r["label"] = np.array([int(x[col["label"]]) for x in rows])
        r["saves"] = np.array([x[col["saves"]] == "1" for x in rows])
        r["open"] = np.array([x[col["open"]] == "1" for x in rows])
        r["x"] = np.array([[float(x[k]) for k in inputs] for x in rows], dtype=np.float32)
        out.append(r)
    return out


class Head(torch.nn.Module):
    def __init__(self, n_in, hidden):
        super().__init__()
        self.lstm = torch.nn.LSTM(n_in, hidden, batch_first=True)
        self.out = torch.nn.Linear(hidden, 1)

    def forward(self, x):
        h, _ = self.lstm(x)
        return self.out(h).squeeze(-1)


def batch(runs, mean, std):
    n = max(len(r["t"]) for r in runs)
    x = np.zeros((len(runs), n, runs[0]["x"].shape[1]), dtype=np.float32)
    y = np.zeros((len(runs), n), dtype=np.float32)
    m = np.zeros((len(runs), n), dtype=np.float32)
    for i, r in enumerate(runs):
        k = len(r["t"])
        x[i, :k] = (r["x"] - mean) / std
        y[i, :k] = r["label"] == 1
        m[i, :k] = r["label"] >= 0
    return torch.from_numpy(x), torch.from_numpy(y), torch.from_numpy(m)


def chunks(runs, mean, std, length, warmup):
    """Each run cut into pieces of `warmup + length` samples that overlap by `warmup`: the
    loss counts a piece's last `length` samples, after `warmup` samples of context."""
    xs, ys, ms = [], [], []
    for r in runs:
        x = (r["x"] - mean) / std
        n = len(x)
        for end in range(length, n + length, length):
            end = min(end, n)
            start = max(0, end - length - warmup)
            k = end - start
            xi = np.zeros((length + warmup, x.shape[1]), dtype=np.float32)
            yi = np.zeros(length + warmup, dtype=np.float32)
            mi = np.zeros(length + warmup, dtype=np.float32)
            xi[:k] = x[start:end]
            yi[:k] = r["label"][start:end] == 1
            counted = r["label"][start:end] >= 0
            counted[: max(0, k - length)] = False
            mi[:k] = counted
            xs.append(xi)
            ys.append(yi)
            ms.append(mi)
    return torch.from_numpy(np.stack(xs)), torch.from_numpy(np.stack(ys)), torch.from_numpy(np.stack(ms))


def fit(runs, hidden, epochs, seed, length=1000, warmup=300, batch_size=64):
    torch.manual_seed(seed)
    rng = np.random.default_rng(seed)
    allx = np.concatenate([r["x"] for r in runs])
    mean, std = allx.mean(0), allx.std(0) + 1e-6
    x, y, m = chunks(runs, mean, std, length, warmup)
    pos = float((y * m).sum())
    neg = float(((1 - y) * m).sum())
    weight = m * torch.where(y > 0, 0.5 / pos, 0.5 / neg) * len(x)
    head = Head(x.shape[2], hidden)
    opt = torch.optim.Adam(head.parameters(), lr=3e-3)
    for epoch in range(epochs):
        total = 0.0
        for b in np.array_split(rng.permutation(len(x)), max(1, len(x) // batch_size)):
            b = torch.from_numpy(b)
            opt.zero_grad()
            logits = head(x[b])
            loss = (torch.nn.functional.binary_cross_entropy_with_logits(logits, y[b], reduction="none") * weight[b]).sum() / len(b)
            loss.backward()
            torch.nn.utils.clip_grad_norm_(head.parameters(), 1.0)
            opt.step()
            total += float(loss.detach()) * len(b) / len(x)
        if (epoch + 1) % 10 == 0:
            print(f"    epoch {epoch + 1}: loss {total:.4f}", flush=True)
    return head, mean, std, total


def scores(head, mean, std, runs):
    x, _, _ = batch(runs, mean, std)
    with torch.no_grad():
        s = head(x).numpy()
    return [s[i, : len(r["t"])] for i, r in enumerate(runs)]


def auc(runs, s):
    pos = np.concatenate([si[r["label"] == 1] for r, si in zip(runs, s)])
    neg = np.concatenate([si[r["label"] == 0] for r, si in zip(runs, s)])
    if len(pos) == 0 or len(neg) == 0:
        return float("nan")
    allv = np.concatenate([pos, neg])
    ranks = allv.argsort().argsort() + 1.0
    return (ranks[: len(pos)].sum() - len(pos) * (len(pos) + 1) / 2) / (len(pos) * len(neg))


def judge(runs, s, threshold):
    """(tipping runs saved, tipping runs, upright runs alarmed, upright runs, alarms before the window opened)."""
    saved = early = alarmed = 0
    for r, si in zip(runs, s):
        first = np.flatnonzero(si > threshold)
        if not r["tips"]:
            alarmed += len(first) > 0
            continue
        if len(first):
            i = first[0]
            if not r["open"][i]:
                early += 1
            elif r["saves"][i]:
                saved += 1
    tipping = sum(r["tips"] for r in runs)
    return saved, tipping, alarmed, len(runs) - tipping, early


def peaks(runs, s, k):
    """The k-th highest upright-run peak score (k = 0: the highest)."""
    p = sorted((si.max() for r, si in zip(runs, s) if not r["tips"]), reverse=True)
    return p[min(k, len(p) - 1)]


def report(tag, fitted, s_fit, tested, s_test):
    for k in (0, 2):
        saved, tipping, alarmed, upright, early = judge(tested, s_test, peaks(fitted, s_fit, k))
        which = "the highest" if k == 0 else "the third highest"
        print(f"  {tag}, at {which} upright peak: {saved} of {tipping} tipping runs saved, "
              f"{alarmed} of {upright} upright runs alarmed, {early} alarms before the window opened")


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("dump")
    ap.add_argument("--hidden", type=int, default=16)
    ap.add_argument("--epochs", type=int, default=30)
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--threads", type=int, default=2)
    a = ap.parse_args()
    torch.set_num_threads(a.threads)
    start = time.time()
    runs = load(a.dump)
    tipping = sum(r["tips"] for r in runs)
    print(f"{len(runs)} training runs, {tipping} tip without a supervisor; LSTM {a.hidden} units, "
          f"{a.epochs} epochs, seed {a.seed}; loaded in {time.time() - start:.0f} s")
    head, mean, std, loss = fit(runs, a.hidden, a.epochs, a.seed)
    s = scores(head, mean, std, runs)
    print(f"fitted on all runs: loss {loss:.4f}, AUC {auc(runs, s):.3f}")
    report("all runs", runs, s, runs, s)
    upright = sorted(((si.max(), r["name"]) for r, si in zip(runs, s) if not r["tips"]), reverse=True)[:5]
    print("  highest upright peaks: " + ", ".join(f"{n} {v:.2f}" for v, n in upright))
    for r, si in zip(runs, s):
        if r["tips"]:
            inside = si[r["saves"] & r["open"]]
            best = f"{inside.max():.2f}" if len(inside) else "-"
            print(f"    {r['name']}: best score inside its saving ranges {best}")
    for fam in FAMILIES:
        train = [r for r in runs if r["family"] != fam]
        test = [r for r in runs if r["family"] == fam]
        head, mean, std, _ = fit(train, a.hidden, a.epochs, a.seed)
        s_train, s_test = scores(head, mean, std, train), scores(head, mean, std, test)
        print(f"left out {fam}: AUC {auc(test, s_test):.3f}")
        report("left out", train, s_train, test, s_test)
    print(f"({time.time() - start:.0f} s)")


if __name__ == "__main__":
    main()
