#!/usr/bin/env bash
# Drives `kokone replay` from a real terminal (tmux): space pauses, space resumes, q stops.
# Checks that the pause held the replay (recorded on /log, about 1.5 s) and that q stopped it
# (exit 130, fewer frames than recorded).
#   bash tools/check_keyboard.sh KOKONE_BINARY RECORDING.mcap
set -euo pipefail
kokone=$1 recording=$2
scratch=$(mktemp -d)
session="kokone-keys-$$"
trap 'tmux kill-session -t "$session" 2>/dev/null || true; rm -rf "$scratch"' EXIT
tmux new-session -d -s "$session" -x 120 -y 20 \
  "'$kokone' replay '$recording' --pty-emulator --rate 2 --out '$scratch/replay.mcap'; echo \$? > '$scratch/exit'"
sleep 1.0
tmux send-keys -t "$session" ' '   # pause
sleep 1.5
tmux send-keys -t "$session" ' '   # resume
sleep 1.0
tmux send-keys -t "$session" q     # stop
for _ in $(seq 50); do [ -f "$scratch/exit" ] && break; sleep 0.1; done
code=$(cat "$scratch/exit")
python3 - "$scratch/replay.mcap" "$code" <<'PY'
import json, sys
from mcap.reader import make_reader
frames, log = [], []
with open(sys.argv[1], "rb") as f:
    for _, channel, message in make_reader(f).iter_messages(topics=["/replay/frame", "/log"]):
        (frames if channel.topic == "/replay/frame" else log).append(json.loads(message.data))
held = [float(m["message"].split()[3]) for m in log if m["message"].startswith("replay resumed after")]
problems = []
if sys.argv[2] != "130":
    problems.append(f"exit {sys.argv[2]}, expected 130 (stopped by q)")
if not 2 <= len(frames) < 201:
    problems.append(f"{len(frames)} frames sent, expected a few of 201")
if len(held) != 1 or not 0.9 <= held[0] <= 3.0:
    problems.append(f"pauses recorded on /log: {held} s, expected one of about 1.5 s")
print(f"keyboard: {len(frames)} frames sent, paused {held} s, exit {sys.argv[2]}: " + ("ok" if not problems else "; ".join(problems)))
sys.exit(1 if problems else 0)
PY
