#!/usr/bin/env bash
# Live Foxglove streaming and `kokone serve`, checked with a client no one here wrote
# (@foxglove/ws-protocol's FoxgloveClient, pinned in tools/foxglove/package-lock.json):
# 1. a dynamic walk streamed with --foxglove: the client receives every message of every channel,
#    in order, the same bytes as the recording, and the recording is byte for byte the one made
#    without --foxglove;
# 2. a client that subscribes and stops reading: the session ends on time, /log says so;
# 3. `kokone serve`: after a seek, the client receives the recording's messages from the sought
#    time on, in order.
#   bash tools/check_live.sh KOKONE_BINARY
set -euo pipefail
kokone=$1
here="$(cd "$(dirname "$0")" && pwd)"
source "$here/foxglove/client.sh"
scratch=$(mktemp -d)
trap 'kill $(jobs -p) 2>/dev/null || true; rm -rf "$scratch"' EXIT
port=$(free_port)
walk=(walk --gait zmp --steps 4 --solver analytic --out "$scratch/walk.mcap")
# Without a viewer, then with one (same output path: the command line is part of the file).
"$kokone" "${walk[@]}" > /dev/null
mv "$scratch/walk.mcap" "$scratch/plain.mcap"
"$kokone" "${walk[@]}" --foxglove "127.0.0.1:$port" --foxglove-wait-s 20 > /dev/null 2> "$scratch/walk.err" &
sleep 0.5
node "$here/foxglove/live_client.mjs" "ws://127.0.0.1:$port" > "$scratch/received.jsonl"
wait %1
cmp "$scratch/plain.mcap" "$scratch/walk.mcap"
echo "live: the recording streamed to Foxglove is byte for byte the one made without"
python3 - "$scratch/walk.mcap" "$scratch/received.jsonl" <<'PY'
import hashlib, json, sys
from collections import defaultdict
from mcap.reader import make_reader
want, got = defaultdict(list), defaultdict(list)
with open(sys.argv[1], "rb") as f:
    for _, channel, message in make_reader(f).iter_messages(log_time_order=False):
        want[channel.topic].append((message.log_time, hashlib.sha256(message.data).hexdigest()))
for line in open(sys.argv[2]):
    r = json.loads(line)
    got[r["topic"]].append((int(r["log_time_ns"]), r["sha"]))
problems = [f"{t}: {len(got.get(t, []))} of {len(m)} messages, or not the same in order" for t, m in want.items() if got.get(t) != m]
if not got.get("/robot_description"):
    problems.append("no URDF on /robot_description")
total = sum(len(m) for m in want.values())
print(f"live: {total} messages on {len(want)} channels received in order, the same bytes, and the URDF: " + ("ok" if not problems else "; ".join(problems)))
sys.exit(1 if problems else 0)
PY
# 2. A viewer that hangs: the GA walk records every generation (over 100 000 messages).
port2=$(free_port)
start=$(date +%s.%N)
"$kokone" walk --gait zmp --solver ga --foxglove "127.0.0.1:$port2" --foxglove-wait-s 20 --out "$scratch/stalled.mcap" > /dev/null 2> "$scratch/stalled.err" &
sleep 0.5
timeout 120 node "$here/foxglove/live_client.mjs" "ws://127.0.0.1:$port2" --stall > /dev/null 2>&1 || true
wait %1
end=$(date +%s.%N)
python3 - "$scratch/stalled.mcap" "$(python3 -c "print($end - $start)")" <<'PY'
import json, sys
from mcap.reader import make_reader
log = []
with open(sys.argv[1], "rb") as f:
    for _, _, m in make_reader(f).iter_messages(topics=["/log"]):
        log.append(json.loads(m.data)["message"])
said = [l for l in log if l.startswith("live stream:")]
wall = float(sys.argv[2])
problems = []
if not said:
    problems.append(f"/log says nothing of the stalled viewer: {log}")
if wall > 60:
    problems.append(f"the session took {wall:.1f} s")
print(f"live: a viewer that stopped reading: the session took {wall:.1f} s; /log: {said}: " + ("ok" if not problems else "; ".join(problems)))
sys.exit(1 if problems else 0)
PY
# 3. kokone serve: seek to 2 s after the start, play at 4x for 1.5 s.
port3=$(free_port)
"$kokone" serve "$scratch/walk.mcap" --foxglove "127.0.0.1:$port3" --duration-s 6 2> "$scratch/serve.err" &
sleep 0.5
seek_ns=2000000000
node "$here/foxglove/live_client.mjs" "ws://127.0.0.1:$port3" --seek-ns $seek_ns --speed 4 --for-ms 2000 > "$scratch/served.jsonl"
wait %1 || true
python3 - "$scratch/walk.mcap" "$scratch/served.jsonl" $seek_ns <<'PY'
import hashlib, json, sys
from mcap.reader import make_reader
seek = int(sys.argv[3])
with open(sys.argv[1], "rb") as f:
    want = sorted(((m.log_time, c.topic, hashlib.sha256(m.data).hexdigest()) for _, c, m in make_reader(f).iter_messages(log_time_order=False)), key=lambda x: x[0])
got = [(int(r["log_time_ns"]), r["topic"], r["sha"]) for r in map(json.loads, open(sys.argv[2])) if r["topic"] != "/robot_description"]
expected = [w for w in want if w[0] >= seek][: len(got)]
problems = []
if len(got) < 100:
    problems.append(f"only {len(got)} messages after the seek")
if [g[0] for g in got] != sorted(g[0] for g in got):
    problems.append("messages out of time order")
if sorted(got) != sorted(expected):
    problems.append("not the recording's messages from the sought time on")
print(f"serve: seek to {seek / 1e9:.1f} s: {len(got)} messages from {got[0][0] / 1e9 if got else 0:.3f} s, the recording's from the sought time: " + ("ok" if not problems else "; ".join(problems)))
sys.exit(1 if problems else 0)
PY
