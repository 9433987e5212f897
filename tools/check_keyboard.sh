#!/usr/bin/env bash
# Drives `kokone replay` from a real terminal (tmux): space pauses, space resumes, q stops;
# then the rosbag2 keys: --start-paused, → one frame at a time, ↑ faster, shown on screen.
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

# The rosbag2 keys: start paused, → three times (exactly three frames), ↑ twice (10% faster
# each, on /log), space to run on, q to stop.
session2="kokone-keys2-$$"
trap 'tmux kill-session -t "$session" 2>/dev/null || true; tmux kill-session -t "$session2" 2>/dev/null || true; rm -rf "$scratch"' EXIT
tmux new-session -d -s "$session2" -x 120 -y 20 \
  "'$kokone' replay '$recording' --pty-emulator --start-paused --out '$scratch/steps.mcap'; echo \$? > '$scratch/exit2'"
sleep 1.5
for _ in 1 2 3; do tmux send-keys -t "$session2" Right; sleep 0.4; done
sleep 1.0
screen=$(tmux capture-pane -p -t "$session2")
tmux send-keys -t "$session2" Up
sleep 0.2
tmux send-keys -t "$session2" Up
sleep 0.2
tmux send-keys -t "$session2" ' '   # run on
sleep 1.0
tmux send-keys -t "$session2" q
for _ in $(seq 50); do [ -f "$scratch/exit2" ] && break; sleep 0.1; done
python3 - "$scratch/steps.mcap" "$(cat "$scratch/exit2")" "$screen" <<'PY'
import json, sys
from mcap.reader import make_reader
frames, log = [], []
with open(sys.argv[1], "rb") as f:
    for _, channel, message in make_reader(f).iter_messages(topics=["/replay/frame", "/log"]):
        (frames if channel.topic == "/replay/frame" else log).append((message.log_time, json.loads(message.data)))
text = [m["message"] for _, m in log]
stepped = [t for t, m in log if m["message"].startswith("replay stepped to pose")]
resumed = [t for t, m in log if m["message"].startswith("replay resumed after")]
speeds = [m for m in text if m.startswith("replay speed")]
problems = []
if sys.argv[2] != "130":
    problems.append(f"exit {sys.argv[2]}, expected 130 (stopped by q)")
if len(stepped) != 3:
    problems.append(f"{len(stepped)} steps on /log, expected 3")
before = [t for t, _ in frames if not resumed or t < resumed[0]]
if len(before) != 3:
    problems.append(f"{len(before)} frames sent while paused, expected exactly 3 (one per →)")
# Two presses read in one poll make one change.
if not 1 <= len(speeds) <= 2 or "×1.21" not in speeds[-1]:
    problems.append(f"speed changes on /log: {speeds}, expected ×1.21 at the end")
if len(frames) <= 3:
    problems.append(f"{len(frames)} frames in all: the replay did not run on after space")
if "PAUSED" not in sys.argv[3]:
    problems.append(f"the screen does not show the pause: {sys.argv[3]!r}")
print(f"keys: 3 steps sent {len(before)} frames, speeds {speeds}, {len(frames)} frames in all, exit {sys.argv[2]}: " + ("ok" if not problems else "; ".join(problems)))
sys.exit(1 if problems else 0)
PY
