#!/usr/bin/env bash
# Validates a recording's /tf, /scene, /joint_states and /log messages against Foxglove's
# published JSON schemas (@foxglove/schemas, pinned in tools/foxglove/package-lock.json).
#   bash tools/check_foxglove.sh RECORDING.mcap
set -euo pipefail
here="$(cd "$(dirname "$0")" && pwd)"
if [ ! -d "$here/foxglove/node_modules/@foxglove/schemas" ]; then
  (cd "$here/foxglove" && npm ci --silent --no-audit --no-fund)
fi
scratch=$(mktemp -d)
trap 'rm -rf "$scratch"' EXIT
python3 "$here/foxglove/extract.py" "$1" "$scratch/messages.jsonl"
node "$here/foxglove/check.mjs" "$scratch/messages.jsonl"
