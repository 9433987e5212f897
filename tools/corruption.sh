#!/usr/bin/env bash
# The random corruption of every golden recording through every reader, at full coverage (CI
# runs the first 30 cases per golden of the same seeded sequence, in `cargo test`):
#   bash tools/corruption.sh [CASES_PER_GOLDEN]   (default 500: some 30 minutes on two cores)
set -euo pipefail
cd "$(dirname "$0")/.."
export CARGO_TARGET_DIR="${CARGO_TARGET_DIR:-$HOME/.cache/kokone-target}"
KOKONE_CORRUPTION_CASES="${1:-500}" cargo test --release --workspace --locked --test hostile \
  random_corruption_of_every_golden_recording_through_every_reader -- --nocapture
