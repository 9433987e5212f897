#!/usr/bin/env bash
# The project's test command (README): one release build shared by tests, benches and the
# binary, every test of the workspace, then independent checks of what Kokone writes:
# a recording read by the Python `mcap` package, its Foxglove messages validated against
# @foxglove/schemas, the URDF's kinematics by yourdfpy, and the SVG pictures rendered by
# rsvg-convert, its rerun export by `rerun rrd verify`, replay's keys in a tmux terminal, live
# Foxglove streaming and `kokone serve` by @foxglove/ws-protocol's client, live rerun by the rerun
# CLI (--rerun-connect; --rerun-spawn with the real viewer under Xvfb), and
# recovered damaged goldens by the Python `mcap` package, the simulator by MuJoCo (the Python
# `mujoco` package), a tuning study shared by two Optuna workers. Missing Python/npm/Debian packages
# are installed.
set -euo pipefail
cd "$(dirname "$0")/.."
# Reuse one build across clean clones on the same machine (the rerun crate is slow to build).
export CARGO_TARGET_DIR="${CARGO_TARGET_DIR:-$HOME/.cache/kokone-target}"
cargo test --release --workspace --locked

python3 -c 'import mcap, yourdfpy, mujoco, scipy, jsonschema, lz4, zstandard, optuna' 2>/dev/null || python3 -m pip install --quiet --disable-pip-version-check 'mcap==1.6.0' 'yourdfpy==0.0.60' 'mujoco==3.3.0' 'scipy==1.17.1' 'jsonschema==4.26.0' 'lz4==4.4.5' 'zstandard==0.26.0' 'optuna==4.5.0'
# Debian packages: rsvg-convert renders the SVGs, tmux gives the keyboard check a terminal,
# Chromium renders the rerun web viewer, Xvfb and Mesa's software Vulkan give the native
# rerun viewer (--rerun-spawn) a display. need_deb COMMAND-OR-/PATH PACKAGE.
need_deb() {
  case "$1" in
    /*) [ -e "$1" ] && return 0 ;;
    *) command -v "$1" >/dev/null && return 0 ;;
  esac
  if [ "$(id -u)" = 0 ]; then
    (apt-get install -y -q "$2" || (apt-get update -q && apt-get install -y -q "$2")) >/dev/null
  else
    echo "tools/test.sh: $1 is missing: sudo apt-get install $2" >&2
    exit 1
  fi
}
need_deb rsvg-convert librsvg2-bin
need_deb tmux tmux
need_deb chromium chromium
need_deb Xvfb xvfb
need_deb /usr/share/vulkan/icd.d/lvp_icd.x86_64.json mesa-vulkan-drivers
kokone="$CARGO_TARGET_DIR/release/kokone"
scratch=$(mktemp -d)
trap 'rm -rf "$scratch"' EXIT
"$kokone" walk --out "$scratch/walk.mcap" > "$scratch/walk.txt"
python3 tools/check_mcap.py "$scratch/walk.mcap" --poses 25 --ga
# Another writer's valid files are valid: the Python `mcap` writer's, with lz4, zstd and no
# compression, pass `kokone check` and `inspect` finds no damage.
python3 tools/foreign_mcap.py "$scratch/foreign"
for f in "$scratch"/foreign/*.mcap; do
  "$kokone" check "$f" > /dev/null
  "$kokone" inspect --json "$f" | python3 -c 'import json, sys; v = json.load(sys.stdin); assert v["complete"] and not v["damage"], v'
done
echo "foreign MCAP: $(ls "$scratch"/foreign/*.mcap | wc -l) files of the Python mcap writer pass kokone check"
bash tools/check_foxglove.sh "$scratch/walk.mcap"
python3 tools/check_urdf.py "$kokone"
bash tools/check_rrd.sh "$kokone" "$scratch/walk.mcap"
# The dynamic walk's recording (4 steps of 0.2 s: the hip lowered, then 141 ticks of 20 ms), with
# its footsteps, ZMPs and centre of mass, through the same readers.
"$kokone" walk --gait zmp --steps 4 --step-time-s 0.2 --solver analytic --out "$scratch/zmp.mcap" > /dev/null
python3 tools/check_mcap.py "$scratch/zmp.mcap" --poses 142 --dynamic
bash tools/check_foxglove.sh "$scratch/zmp.mcap"
bash tools/check_rrd.sh "$kokone" "$scratch/zmp.mcap"
bash tools/check_keyboard.sh "$kokone" recordings/walk-analytic.mcap
bash tools/check_live.sh "$kokone"
bash tools/check_teleop.sh "$kokone"
bash tools/check_rerun_live.sh "$kokone"
bash tools/check_rerun_spawn.sh "$kokone"
bash tools/check_rerun_screenshot.sh "$kokone" recordings/walk-zmp.mcap "$scratch/rerun-walk-zmp.png"
for golden in recordings/*.mcap; do bash tools/check_recover.sh "$kokone" "$golden"; done
# The simulator against MuJoCo: the sanity cases (the stance held, tilted 5° and 20° at the start,
# one foot, the thesis' examples 3 and 4, the arms and head swung), the golden walks replayed
# into the simulator, and the dynamic walk.
stance=recordings/targets/stance-10s.json
"$kokone" run --sim --solver analytic --targets "$stance" --out "$scratch/sim-stance.mcap" > /dev/null
"$kokone" run --sim --solver analytic --targets "$stance" --sim-pitch-deg 5 --out "$scratch/sim-tilt5.mcap" > /dev/null
"$kokone" run --sim --solver analytic --targets "$stance" --sim-pitch-deg 20 --out "$scratch/sim-tilt20.mcap" > /dev/null || [ $? = 4 ]
"$kokone" replay recordings/thesis-example-4.mcap --sim --out "$scratch/sim-example-4.mcap" > /dev/null || [ $? = 4 ]
for walk in walk-analytic walk-ga-seed1; do
  "$kokone" replay "recordings/$walk.mcap" --sim --out "$scratch/sim-$walk.mcap" > /dev/null
done
# The dynamic walk (30 steps at 5 cm/s, a frame every 20 ms) in both engines.
"$kokone" walk --gait zmp --solver analytic --sim --out "$scratch/sim-zmp.mcap" > /dev/null
python3 tools/check_sim_mujoco.py "$scratch"/sim-*.mcap recordings/sim-*.mcap
# The closed loop closed in MuJoCo: an unchanged `kokone walk --port PTY --balance` against
# MuJoCo behind an SSC-32 on a pty (tools/mujoco_ssc32.py, real time), and the two engines'
# sensor counts on the still stance and a 5° tilt.
python3 tools/check_mujoco_loop.py --kokone "$kokone"
# The simulated robot's link boxes beside the planned one's, in rerun; a balanced walk's
# estimate and corrections.
bash tools/check_rrd.sh "$kokone" "$scratch/sim-walk-ga-seed1.mcap"
bash tools/check_rrd.sh "$kokone" recordings/sim-walk-zmp-balanced.mcap
# The shipped Foxglove layout's panels and message paths against the recordings' own schemas.
python3 tools/check_layout.py tools/foxglove-layout.json recordings/*.mcap
# Tuning beyond one machine: two Optuna workers (tools/optuna_tune.py) on one SQLite study,
# each driving `kokone trial`.
python3 tools/check_optuna.py --kokone "$kokone"
# What fells a trial's worlds (tools/world_ablation.py): worlds whose only condition is the joint
# zero offsets (±3°) fall, and each stands once they are taken out, walked again from its flags.
# The walk is the 0.3 s one of before, closed loop (the default on 0.2 s steps stands both).
cat > "$scratch/offsets-only.json" <<'JSON'
{"servo_stiffness_scale": [1, 1], "mass_scale": [1, 1], "com_offset_max_m": 0, "friction": [0.8, 0.8],
 "slope_max_rad": 0, "push_max_n_s": 0, "joint_offset_max_rad": 0.0524, "sensor_delay_s": [0, 0]}
JSON
python3 -c 'import json, sys; d = json.load(open(sys.argv[1])); d["balance"] = {}; print(json.dumps(d))' \
  docs/walk-0.3s-steps.json > "$scratch/walk-0.3s-balanced.json"
python3 tools/world_ablation.py --kokone "$kokone" "$scratch/walk-0.3s-balanced.json" --worlds 2 --seed 4 \
  --ranges "$scratch/offsets-only.json" > "$scratch/ablation.txt"
test "$(grep -c '^world .*stands without: joint offsets$' "$scratch/ablation.txt")" = 2 || { cat "$scratch/ablation.txt"; exit 1; }
echo "world ablation: both offset-only worlds of seed 4 fall and stand without their offsets"
# A `kokone tune` study file: sound to `kokone check`, and each message valid against the schema
# its channel embeds, read by the Python `mcap` package and `jsonschema`.
echo '{"zmp": {"footsteps": {"steps": 4}}, "balance": {}}' > "$scratch/from.json"
"$kokone" tune --from "$scratch/from.json" --budget 5 --worlds 2 --out "$scratch/study.mcap" > /dev/null
"$kokone" check "$scratch/study.mcap" > /dev/null
python3 - "$scratch/study.mcap" <<'PY'
import json, sys, jsonschema
from mcap.reader import make_reader
counts = {}
with open(sys.argv[1], "rb") as f:
    for schema, channel, message in make_reader(f).iter_messages():
        jsonschema.validate(json.loads(message.data), json.loads(schema.data))
        counts[channel.topic] = counts.get(channel.topic, 0) + 1
assert counts.get("/tune/trial") == 5 and counts.get("/tune/best", 0) >= 1 and set(counts) == {"/tune/trial", "/tune/best"}, counts
print(f"tune study: {counts} valid against their schemas (mcap, jsonschema)")
PY
# The ZMP preview controller against scipy's Riccati solver.
python3 tools/check_preview.py "$kokone"
"$kokone" plot "$scratch/walk.mcap" --out "$scratch/plots" > /dev/null
"$kokone" plot "$scratch/zmp.mcap" --out "$scratch/plots-zmp" > /dev/null
test -f "$scratch/plots-zmp/zmp.svg"
"$kokone" plot recordings/sim-walk-zmp-balanced.mcap --out "$scratch/plots-balance" > /dev/null
test -f "$scratch/plots-balance/balance.svg"
for svg in "$scratch"/plots/*.svg "$scratch"/plots-zmp/*.svg "$scratch"/plots-balance/*.svg; do
  rsvg-convert "$svg" -o "${svg%.svg}.png"
done
echo "rendered $(ls "$scratch"/plots/*.png "$scratch"/plots-zmp/*.png "$scratch"/plots-balance/*.png | wc -l) SVG pictures with rsvg-convert"
