#!/usr/bin/env bash
# Exports a recording to rerun's .rrd with `kokone export rerun` and checks the file with
# `rerun rrd verify` from the rerun-sdk Python package, pinned to the rerun crate's version, and
# what it drew of the robot and the GA by tools/check_rrd_robot.py.
#   bash tools/check_rrd.sh KOKONE_BINARY RECORDING.mcap
set -euo pipefail
version=$(sed -n 's/^rerun = { version = "\([0-9.]*\)".*/\1/p' "$(dirname "$0")/../Cargo.toml")
locked=$(awk '/^name = "rerun"$/ {getline; print $3}' "$(dirname "$0")/../Cargo.lock" | tr -d '"')
if ! python3 -c "import rerun, sys; sys.exit(0 if rerun.__version__ == '$locked' else 1)" 2>/dev/null; then
  python3 -m pip install --quiet --disable-pip-version-check "rerun-sdk==$locked"
fi
scratch=$(mktemp -d)
trap 'rm -rf "$scratch"' EXIT
"$1" export rerun "$2" "$scratch/run.rrd"
python3 -m rerun rrd verify "$scratch/run.rrd"
python3 "$(dirname "$0")/check_rrd_robot.py" "$2" "$scratch/run.rrd"
echo "rerun rrd verify (rerun-sdk $locked, crate $version): ok, $(stat -c %s "$scratch/run.rrd") bytes"
