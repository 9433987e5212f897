#!/usr/bin/env bash
# The project's test command (README): one release build shared by tests, benches and the
# binary, every test of the workspace, then an independent reader's check of a recording.
set -euo pipefail
cd "$(dirname "$0")/.."
# Reuse one build across clean clones on the same machine (the rerun crate is slow to build).
export CARGO_TARGET_DIR="${CARGO_TARGET_DIR:-$HOME/.cache/kokone-target}"
cargo test --release --workspace --locked

# A default walk, read back by the Python `mcap` package (not our reader).
if ! python3 -c 'import mcap' 2>/dev/null; then
  python3 -m pip install --quiet --disable-pip-version-check 'mcap==1.6.0'
fi
scratch=$(mktemp -d)
trap 'rm -rf "$scratch"' EXIT
cargo run --release --locked --quiet -p kokone -- walk --out "$scratch/walk.mcap" > "$scratch/walk.txt"
python3 tools/check_mcap.py "$scratch/walk.mcap" --poses 25 --ga
