#!/usr/bin/env bash
# The project's test command (README): one release build shared by tests, benches and the
# binary, then every test of the workspace.
set -euo pipefail
cd "$(dirname "$0")/.."
# Reuse one build across clean clones on the same machine (the rerun crate is slow to build).
export CARGO_TARGET_DIR="${CARGO_TARGET_DIR:-$HOME/.cache/kokone-target}"
cargo test --release --workspace --locked
