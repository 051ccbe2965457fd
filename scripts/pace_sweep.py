"""Issue 31: does a slower pace alone keep the dynamic tip-overs upright?

Open loop, no supervisor: each scenario file is driven along the same path at `scale` of its
speed (every segment's speed and yaw rate times `scale`, its duration over `scale`), and the
run is judged by its own labels (`tipped_over` anywhere: it tipped).

    python3 scripts/pace_sweep.py TIPGUARD SCENARIO[,..] SEED[,..] SCALE[,..]

TIPGUARD is the `tipguard` binary (target/release/tipguard); SCENARIO a name in scenarios/.
"""
import csv
import os
import re
import subprocess
import sys
import tempfile


def scaled(text, s):
    text = re.sub(r"duration_s = ([0-9.]+)", lambda m: f"duration_s = {float(m.group(1)) / s:.4f}", text)
    text = re.sub(r"speed_mps = (-?[0-9.]+)", lambda m: f"speed_mps = {float(m.group(1)) * s:.5f}", text)
    return re.sub(r"yaw_rate_radps = (-?[0-9.]+)", lambda m: f"yaw_rate_radps = {float(m.group(1)) * s:.5f}", text)


def main():
    if len(sys.argv) != 5:
        sys.exit(__doc__)
    tipguard, names, seeds, scales = sys.argv[1:]
    root = os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "scenarios")
    with tempfile.TemporaryDirectory() as tmp:
        print("| scenario | seed | " + " | ".join(f"x{s}" for s in scales.split(",")) + " |")
        print("|---|---|" + "---|" * len(scales.split(",")))
        for name in names.split(","):
            source = open(os.path.join(root, f"{name}.toml")).read()
            for seed in seeds.split(","):
                cells = []
                for s in scales.split(","):
                    path = os.path.join(tmp, f"{name}_x{s}.toml")
                    open(path, "w").write(scaled(source, float(s)))
                    out = os.path.join(tmp, f"{name}_x{s}_s{seed}")
                    subprocess.run([tipguard, "simulate", "--scenario-file", path, "--seed", seed,
                                    "--out", out, "--no-picture"], check=True, capture_output=True)
                    trial = next(f for f in os.listdir(out) if f.endswith(".csv"))
                    rows = list(csv.DictReader(open(os.path.join(out, trial))))
                    tipped = any(r["label"] == "tipped_over" for r in rows)
                    cells.append(f"{'tips' if tipped else 'upright'} ({float(rows[-1]['t']):.1f} s)")
                print(f"| {name} | {seed} | " + " | ".join(cells) + " |", flush=True)


if __name__ == "__main__":
    main()
