#!/usr/bin/env python3
"""kokone-sim's speed beside MuJoCo's, on the same robot, the same commands, the same 5 ms step.

One run:
1. `kokone walk --sim --solver analytic --cycles N` records the walk (its SSC-32 bytes and, in
   /sim/state, the angle each servo was commanded at every 10 ms);
2. `cargo bench --bench sim -- unrecorded` steps kokone-sim on that recording's bytes (the board
   model and the physics, nothing recorded: what a tuning trial runs), criterion's median;
3. MuJoCo 3 steps the same robot (tools/check_sim_mujoco.py's model) at the same step on the
   same commanded angles, twice:
   - with the servo model of the cross-check (torque–speed line, proportional band, deadband,
     damping) computed in Python at every step, as tools/check_sim_mujoco.py runs it;
   - with MuJoCo's own position actuators (proportional to the stall torque at the full-torque
     error, damped, force-limited at stall; no torque–speed line, no deadband) and the command
     changed every 10 ms, so that the loop is MuJoCo's C code (`mj_step` with `nstep`).
   Each is timed `--runs` times; the fastest is given (the machine's noise only slows a run).

Prints a Markdown table, or JSON with --json. The ratio is MuJoCo's wall time ÷ kokone-sim's:
above 1, kokone-sim is the faster.

Usage: sim_speed.py [--kokone target/release/kokone] [--cycles 20] [--runs 3] [--json]
"""

import argparse
import json
import os
import re
import subprocess
import sys
import tempfile
import time

import mujoco
import numpy as np

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import check_sim_mujoco as cs  # noqa: E402

STEP_S = 0.005


def kokone_sim_s(recording, root):
    """Criterion's median for the unrecorded SimPort on `recording`, seconds."""
    env = dict(os.environ, KOKONE_SIM_BENCH_RECORDING=recording)
    out = subprocess.run(
        ["cargo", "bench", "--workspace", "--bench", "sim", "--", "unrecorded"],
        cwd=root, env=env, capture_output=True, text=True,
    )
    if out.returncode != 0:
        raise SystemExit(f"sim_speed: cargo bench failed:\n{out.stderr[-2000:]}")
    m = re.search(r"unrecorded[^\n]*\n\s*time:\s*\[\S+ \S+ (\S+) (\S+) \S+ \S+\]", out.stdout)
    if not m:
        raise SystemExit(f"sim_speed: no criterion estimate in:\n{out.stdout[-2000:]}")
    value, unit = float(m.group(1)), m.group(2)
    return value * {"s": 1.0, "ms": 1e-3, "µs": 1e-6}[unit]


def mujoco_native_s(recording, runs):
    """MuJoCo's own position servos on the recorded commands, C loop: the fastest of `runs`."""
    states, verdict, urdf, description = cs.read(recording)
    options = verdict["options"]
    servo = options["servo"]
    names = states[0]["joint_names"]
    kp = servo["stall_torque_n_m"] / servo["full_torque_error_rad"]

    def actuators(spec):
        # check_sim_mujoco adds motors; turn each into a position servo.
        for a in spec.actuators:
            a.gaintype = mujoco.mjtGain.mjGAIN_FIXED
            a.gainprm[0] = kp
            a.biastype = mujoco.mjtBias.mjBIAS_AFFINE
            a.biasprm[0:3] = [0.0, -kp, -servo["damping_n_m_s_per_rad"]]
            a.forcelimited = mujoco.mjtLimited.mjLIMITED_TRUE
            a.forcerange = [-servo["stall_torque_n_m"], servo["stall_torque_n_m"]]

    model = cs.build(urdf, description, options, names, extra=actuators, timestep_s=STEP_S)
    neutral = {j["name"]: j["neutral_rad"] for side in ["right", "left"] for j in description["legs"][side]["joints"]}
    neutral.update({j["name"]: j["neutral_rad"] for j in description["other_joints"]})
    commanded = np.array([s["commanded_rad"] for s in states])
    times = np.array([s["time_s"] for s in states])
    steps = int(round(verdict["duration_s"] / STEP_S))
    per_state = max(1, int(round((times[1] - times[0]) / STEP_S))) if len(times) > 1 else 1
    best, tilt = None, 0.0
    for _ in range(runs):
        data = mujoco.MjData(model)
        cs.place(model, data, [neutral[n] for n in names], names, options["initial_pitch_rad"], description["foot"])
        start = time.perf_counter()
        done, k, max_tilt = 0, 0, 0.0
        while done < steps:
            data.ctrl[:] = commanded[min(k, len(commanded) - 1)]
            n = min(per_state, steps - done)
            mujoco.mj_step(model, data, nstep=n)
            done += n
            k += 1
            x, y = data.qpos[4], data.qpos[5]
            max_tilt = max(max_tilt, np.arccos(np.clip(1 - 2 * (x * x + y * y), -1, 1)))
        wall = time.perf_counter() - start
        best = wall if best is None else min(best, wall)
        tilt = max_tilt
    return best, float(np.degrees(tilt))


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--kokone", default="target/release/kokone")
    parser.add_argument("--cycles", type=int, default=20)
    parser.add_argument("--runs", type=int, default=3)
    parser.add_argument("--json", action="store_true")
    args = parser.parse_args()
    if not os.access(args.kokone, os.X_OK):
        sys.exit(f"sim_speed: {args.kokone} is not an executable kokone (build it: cargo build --release)")
    if args.cycles < 1 or args.runs < 1:
        sys.exit("sim_speed: --cycles and --runs must be at least 1")
    root = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
    with tempfile.TemporaryDirectory() as tmp:
        recording = os.path.join(tmp, "walk.mcap")
        walk = subprocess.run(
            [args.kokone, "walk", "--sim", "--solver", "analytic", "--cycles", str(args.cycles), "--out", recording],
            capture_output=True, text=True,
        )
        if walk.returncode != 0:
            raise SystemExit(f"sim_speed: kokone walk failed: {walk.stderr.strip()}")
        kokone_s = kokone_sim_s(recording, root)
        python_loop = []
        for _ in range(args.runs):
            _, _, r = cs.simulate(recording, 2.0, timestep_s=STEP_S)
            python_loop.append(r)
        py_best = min(python_loop, key=lambda r: r["mujoco_wall_s"])
        native_s, native_tilt = mujoco_native_s(recording, args.runs)
    robot_s = py_best["duration_s"]
    rows = [
        ("kokone-sim (rapier multibody; the board model, nothing recorded)", kokone_s, None),
        ("MuJoCo, the cross-check's servo model in Python each step", py_best["mujoco_wall_s"], py_best["mujoco_max_tilt_deg"]),
        ("MuJoCo, its own position actuators, C loop", native_s, native_tilt),
    ]
    result = {
        "robot_s": robot_s,
        "step_s": STEP_S,
        "rows": [{"what": w, "wall_s": s, "real_time": robot_s / s, "mujoco_over_kokone": s / kokone_s, "max_tilt_deg": t} for w, s, t in rows],
    }
    if args.json:
        print(json.dumps(result, indent=2))
        return
    print(f"The {args.cycles}-cycle walk, {robot_s:.1f} s of robot time, {STEP_S * 1000:.0f} ms steps")
    print()
    print("| engine | wall | × real time | MuJoCo's time ÷ kokone-sim's |")
    print("|---|---:|---:|---:|")
    for r in result["rows"]:
        print(f"| {r['what']} | {r['wall_s']:.2f} s | {r['real_time']:.0f}× | {r['mujoco_over_kokone']:.2f} |")


if __name__ == "__main__":
    main()
