#!/usr/bin/env bash
# `--rerun-spawn` as a user runs it: the pinned rerun-sdk's viewer is the `rerun` on the PATH,
# on an X display (Xvfb; the viewer draws with Mesa's software Vulkan). The session starts it,
# streams to it and ends; the viewer stays open with the session in it. What the viewer holds
# is then read back through its own gRPC proxy by the rerun CLI (`rerun --save FILE URL`): it
# passes `rerun rrd verify` and holds the same entities as `kokone export rerun` of the
# session's recording.
#   bash tools/check_rerun_spawn.sh KOKONE_BINARY
set -euo pipefail
kokone=$1
locked=$(awk '/^name = "rerun"$/ {getline; print $3}' "$(dirname "$0")/../Cargo.lock" | tr -d '"')
cli="$(python3 -c 'import site; print(site.getsitepackages()[0])')/rerun_sdk/rerun_cli/rerun"
[ -x "$cli" ] || { echo "check_rerun_spawn: the rerun CLI of rerun-sdk $locked is missing (tools/check_rrd.sh installs it)" >&2; exit 1; }
# rerun's spawn uses port 9876 and connects to whatever listens there instead of starting one.
if python3 -c "import socket; socket.create_connection(('127.0.0.1', 9876), 0.2)" 2>/dev/null; then
  echo "check_rerun_spawn: port 9876 is in use (a rerun viewer already runs?): stop it first" >&2
  exit 1
fi
scratch=$(mktemp -d)
cleanup() {
  # The spawned viewer (argv[0] is `rerun`, found on the PATH); port 9876 was free at the start.
  pkill -f "^rerun --port=9876" 2>/dev/null || true
  kill $(jobs -p) 2>/dev/null || true
  rm -rf "$scratch"
}
trap cleanup EXIT
mkdir -p "$scratch/bin" "$scratch/xdg"
chmod 700 "$scratch/xdg"
ln -s "$cli" "$scratch/bin/rerun"
display=:$((100 + RANDOM % 400))
Xvfb "$display" -screen 0 1600x1000x24 -nolisten tcp > "$scratch/xvfb.log" 2>&1 &
for _ in $(seq 50); do
  [ -S "/tmp/.X11-unix/X${display#:}" ] && break
  sleep 0.1
done
export DISPLAY=$display XDG_RUNTIME_DIR="$scratch/xdg"
PATH="$scratch/bin:$PATH" "$kokone" walk --gait zmp --steps 4 --solver analytic --rerun-spawn \
  --out "$scratch/walk.mcap" > /dev/null 2> "$scratch/walk.err"
if ! grep -q "rerun: streaming to Spawn" "$scratch/walk.err"; then
  echo "check_rerun_spawn: the session did not stream to a spawned viewer:" >&2
  cat "$scratch/walk.err" >&2
  exit 1
fi
if ! pgrep -f "^rerun --port=9876" > /dev/null; then
  echo "check_rerun_spawn: no viewer is running after the session" >&2
  exit 1
fi
port=$(python3 -c 'import socket; s=socket.socket(); s.bind(("127.0.0.1",0)); print(s.getsockname()[1])')
# The saver takes what the viewer's proxy holds, then waits for more: stopped after 10 s.
timeout 10 "$cli" --port "$port" --save "$scratch/received.rrd" rerun+http://127.0.0.1:9876/proxy > "$scratch/save.log" 2>&1 || [ $? = 124 ]
"$kokone" export rerun "$scratch/walk.mcap" "$scratch/file.rrd" > /dev/null
. "$(dirname "$0")/rrd_entities.sh"
same_entities "$cli" "$scratch/received.rrd" "$scratch/file.rrd" "check_rerun_spawn"
echo "rerun spawn: a viewer started by --rerun-spawn (rerun $locked, Xvfb) holds the file export's $(wc -l < "$scratch/file.txt") entities, read back through its proxy; $(grep -o 'rerun: .*' "$scratch/walk.err" | tail -1)"
