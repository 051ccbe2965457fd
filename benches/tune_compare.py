#!/usr/bin/env python3
"""Budget each `tipguard tune` study spent to reach a validation loss, BOHB beside random search.

    python3 benches/tune_compare.py STUDY_DIR...

Reads each study's `study.sqlite` (the standard library's sqlite3; the studies may still be
running) and prints, per study, its method, search seed, final best full-budget validation loss, and
the epochs trained (every run's epochs, in the order runs finished) and wall seconds until
its best full-budget loss first fell to each target. The targets are the 25th, 50th and 75th
percentiles of the final best losses of all studies given, so they are reachable by some
and not by others; a study that never reaches a target counts as infinite. The last lines
give, per method and target, the median over repetitions (seeds) and the ratio BOHB/random.
"""

import math
import sqlite3
import statistics
import sys
from pathlib import Path


def study(path):
    # Not mode=ro: a read-only connection cannot create the WAL index of a study whose
    # writer has closed; only SELECTs are run.
    file = Path(path) / "study.sqlite"
    if not file.is_file():
        sys.exit(f"{path}: no study.sqlite here (is it a `tipguard tune --out` folder?)")
    db = sqlite3.connect(file)
    meta = dict(db.execute("SELECT key, value FROM study"))
    rows = db.execute(
        "SELECT epochs, status, val_loss, epochs_run, finished FROM trials "
        "WHERE status != 'running' ORDER BY finished"
    ).fetchall()
    full = max((r[0] for r in rows), default=0)
    spent, curve, best = 0, [], math.inf
    for epochs, status, loss, run, finished in rows:
        spent += run or 0
        if status == "done" and epochs == full and loss < best:
            best = loss
            curve.append((spent, finished, best))
    return meta["method"], int(meta.get("search_seed", meta["seed"])), best, curve


def to_reach(curve, target):
    for spent, finished, best in curve:
        if best <= target:
            return spent, finished
    return math.inf, math.inf


def main(dirs):
    studies = [(d, *study(d)) for d in dirs]
    finals = sorted(s[3] for s in studies if math.isfinite(s[3]))
    if not finals:
        sys.exit("no study has a finished full-budget run")
    q = statistics.quantiles(finals, n=4) if len(finals) > 1 else [finals[0]] * 3
    targets = [("p25", q[0]), ("p50", q[1]), ("p75", q[2])]
    head = " | ".join(f"epochs to {n} ({t:.5f}) | s to {n}" for n, t in targets)
    print(f"| study | method | search seed | final best val loss | {head} |")
    print("|" + "---|" * (4 + 2 * len(targets)))
    reach = {}
    for d, method, seed, best, curve in studies:
        cells = []
        for n, t in targets:
            e, s = to_reach(curve, t)
            reach.setdefault((method, n), []).append((e, s))
            cells += [f"{e}", f"{s:.0f}" if math.isfinite(s) else "inf"]
        print(f"| {Path(d).name} | {method} | {seed} | {best:.5f} | " + " | ".join(cells) + " |")
    print()
    print("| target | median epochs, bohb | median epochs, random | ratio | median s, bohb | median s, random | ratio |")
    print("|---|---|---|---|---|---|---|")
    for n, t in targets:
        b = reach.get(("bohb", n), [])
        r = reach.get(("random", n), [])
        if not b or not r:
            continue
        mb, mr = (statistics.median(x[0] for x in v) for v in (b, r))
        sb, sr = (statistics.median(x[1] for x in v) for v in (b, r))
        ratio = lambda a, c: f"{a / c:.2f}" if math.isfinite(a) and math.isfinite(c) and c > 0 else "-"
        print(f"| {n} ({t:.5f}) | {mb} | {mr} | {ratio(mb, mr)} | {sb:.0f} | {sr:.0f} | {ratio(sb, sr)} |")


if __name__ == "__main__":
    if len(sys.argv) < 2:
        sys.exit(__doc__)
    main(sys.argv[1:])
