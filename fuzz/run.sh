#!/bin/bash
# Runs every cargo-fuzz target for SECONDS (default 60) from seeds taken from the repository's
# own files, and prints libFuzzer's execution count for each. cargo-fuzz needs nightly
# features; with only a stable toolchain, RUSTC_BOOTSTRAP=1 enables them, and `-s none`
# skips AddressSanitizer (the readers are safe Rust: a crash is a panic).
set -euo pipefail
cd "$(dirname "$0")"
seconds="${1:-60}"
export RUSTC_BOOTSTRAP=1 TRIAL_ROOT="$(cd .. && pwd)"
export CARGO_TARGET_DIR="${FUZZ_TARGET_DIR:-$HOME/.cache/trial-fuzz-target}"
seed() { local target="$1"; shift; mkdir -p "corpus/$target"; cp "$@" "corpus/$target/"; }
seed xpt ../tests/corpus/good/*.xpt
seed part "$(ls ../tests/corpus/bad/part_*.part | head -1)"
seed csv ../cohorts/smoke.csv ../tests/corpus/good/*.csv
seed mat ../tests/corpus/bad/mat_wrong_rows.mat
seed scenario ../scenarios/smoke.toml ../scenarios/smoke_mpc.toml
cargo fuzz build -s none
for t in xpt part csv mat scenario; do
    cargo fuzz run -s none "$t" "corpus/$t" -- -max_total_time="$seconds" 2>&1 \
        | grep -E "^(#[0-9]+ *DONE|Done|==.*ERROR|thread .* panicked)" | sed "s/^/$t: /"
done
rm -f ../scenarios/.fuzz-*.toml
