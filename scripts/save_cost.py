"""What one save of a tuning trial's run costs in the study's store: 30 writes of a 460 KB
blob (a 47-unit checkpoint's size) with INSERT OR REPLACE, in WAL mode with
synchronous=FULL, as tipguard tune opens its study. Python's sqlite3 is the same engine, not
the tuner itself.

    python3 scripts/save_cost.py PATH   # PATH: a scratch database file, replaced
"""

import os
import sqlite3
import statistics
import sys
import time


def main() -> None:
    if len(sys.argv) != 2:
        sys.exit(__doc__)
    path = sys.argv[1]
    for f in (path, path + "-wal", path + "-shm"):
        if os.path.exists(f):
            os.remove(f)
    db = sqlite3.connect(path, isolation_level=None)
    db.execute("pragma journal_mode=WAL")
    db.execute("pragma synchronous=FULL")
    db.execute(
        "create table runs (iteration integer, config_id integer, epochs integer, "
        "data blob, primary key (iteration, config_id))"
    )
    blob = os.urandom(460_000)
    times = []
    for i in range(30):
        t = time.perf_counter()
        db.execute("insert or replace into runs values (15, 51, ?, ?)", (i, blob))
        times.append(time.perf_counter() - t)
    print(f"median {statistics.median(times) * 1e3:.2f} ms, max {max(times) * 1e3:.2f} ms")


if __name__ == "__main__":
    main()
