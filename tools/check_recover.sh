#!/usr/bin/env bash
# A flipped byte in a golden recording, recovered by Kokone, read by the Python `mcap` package:
# the messages the independent reader finds in the recovered file plus those Kokone says were
# lost must be the messages the independent reader finds in the original.
#   bash tools/check_recover.sh KOKONE_BINARY RECORDING.mcap
set -euo pipefail
kokone=$1 golden=$2
scratch=$(mktemp -d)
trap 'rm -rf "$scratch"' EXIT
python3 - "$golden" "$scratch/bad.mcap" <<'PY'
import sys
from mcap.reader import make_reader
with open(sys.argv[1], "rb") as f:
    chunks = make_reader(f).get_summary().chunk_indexes
middle = chunks[len(chunks) // 2]  # the Python reader says where a chunk is
data = bytearray(open(sys.argv[1], "rb").read())
data[middle.chunk_start_offset + middle.chunk_length // 2] ^= 0x40
open(sys.argv[2], "wb").write(data)
PY
set +e
"$kokone" recover "$scratch/bad.mcap" "$scratch/fixed.mcap" > "$scratch/recover.txt" 2>/dev/null
code=$?
set -e
lost=$("$kokone" inspect --json "$scratch/bad.mcap" 2>/dev/null | python3 -c 'import json,sys; print(json.load(sys.stdin)["messages_lost"] or 0)')
python3 - "$golden" "$scratch/fixed.mcap" "$lost" "$code" <<'PY'
import sys
from mcap.reader import make_reader
def count(path):
    with open(path, "rb") as f:
        return sum(1 for _ in make_reader(f).iter_messages())
original, recovered, lost, code = count(sys.argv[1]), count(sys.argv[2]), int(sys.argv[3]), int(sys.argv[4])
ok = recovered + lost == original and lost > 0 and code == 3
print(f"recover: mcap (Python) reads {recovered} messages in the recovered file, Kokone counts {lost} lost, "
      f"the original holds {original}; exit {code}: " + ("ok" if ok else "MISMATCH"))
sys.exit(0 if ok else 1)
PY
