#!/usr/bin/env bash
# The end-to-end latency benchmark: IMU publisher -> tipguard-supervisor -> controller, three
# processes pinned across the 2 CPUs, over iceoryx2 and beside it over UDP loopback, both wake
# modes, 100 Hz / 1 kHz / 10 kHz, without and with a CPU hog. Builds the release binaries, runs
# every configuration (about 5 minutes with the defaults: 24 runs of 10 s), prints the tables
# and writes target/latency/{report.md,results.csv,latency.png}. Options go to the orchestrator
# (`--help`); `--long 60` adds the 60 s no-loss runs at 10 kHz. See tools/latency/README.md.
set -euo pipefail
cd "$(dirname "$0")/.."
cargo build --release -p tipguard-latency -p tipguard-supervisor
exec "${CARGO_TARGET_DIR:-target}/release/tipguard-latency" "$@"
