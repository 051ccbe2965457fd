"""Runs a gate script (wire/tests/gate_mirrors.rs) through the Python gate
(wire/python/tipguard_gate.py); the same protocol as gate_driver.c."""

import os
import struct
import sys
from types import SimpleNamespace

sys.path.insert(0, os.path.join(os.path.dirname(__file__), "..", "python"))
import tipguard_gate  # noqa: E402


def from_bits(text: str) -> float:
    return struct.unpack("<f", struct.pack("<I", int(text, 16)))[0]


def to_bits(value: float) -> str:
    return "%08x" % struct.unpack("<I", struct.pack("<f", value + 0.0))[0]


def main() -> None:
    gate = None
    out = []
    for line in sys.stdin:
        w = line.split()
        if not w:
            continue
        if w[0] == "config":
            try:
                gate = tipguard_gate.Gate(int(w[1]), from_bits(w[2]), w[3] != "0")
                out.append("config ok")
            except ValueError:
                gate = None
                out.append("config bad")
        elif w[0] == "admit":
            c = SimpleNamespace(
                run_id=int(w[1]), seq=int(w[2]), stamp_ns=int(w[3]), permit_ns=int(w[4]),
                speed_scale=from_bits(w[5]), level=int(w[6]), kind=int(w[7]), version=int(w[8]),
            )
            origin = (int(w[9]) << 64) | int(w[10])
            now = int(w[11])
            code = gate.admit(c, origin, now)
            out.append(f"admit {code} {to_bits(gate.speed(now))}")
        elif w[0] == "speed":
            out.append(f"speed {to_bits(gate.speed(int(w[1])) if gate else 0.0)}")
        else:
            sys.exit(2)
    sys.stdout.write("\n".join(out) + "\n")


if __name__ == "__main__":
    main()
