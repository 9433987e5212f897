#!/usr/bin/env python3
"""The shipped walk in both engines across the servo model, friction and mass: the table of
BENCHMARKS.md ("The shipped walk in the simulator").

Each row runs `kokone walk --sim --solver analytic --cycles N` with one thing varied, reads the
recording's /sim/verdict, and replays its commands into MuJoCo (tools/check_sim_mujoco.py).
Compliance rows come twice: with the simulator's servo alone softer or stiffer (the planner's
droop compensation still assumes the description's 5 degrees), and with the robot description
saying so too (the planner compensates for the servo it is told of, and refuses one-foot poses
that servo cannot hold).

Usage: sim_sweep.py KOKONE [--cycles 20] [--out DIR]
Prints a Markdown table; exits 1 if an engine's verdict differs from the other's.
"""

import argparse
import json
import math
import os
import subprocess
import sys
import tempfile

from mcap.reader import make_reader

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import check_sim_mujoco  # noqa: E402

ROWS = [
    ("(default)", [], None),
    ("--servo-full-torque-error-deg 1.25 (4× stiffer)", ["--servo-full-torque-error-deg", "1.25"], None),
    ("--servo-full-torque-error-deg 2.5", ["--servo-full-torque-error-deg", "2.5"], None),
    ("--servo-full-torque-error-deg 6", ["--servo-full-torque-error-deg", "6"], None),
    ("--servo-full-torque-error-deg 7", ["--servo-full-torque-error-deg", "7"], None),
    ("--servo-full-torque-error-deg 7.5", ["--servo-full-torque-error-deg", "7.5"], None),
    ("--servo-full-torque-error-deg 10 (2× softer)", ["--servo-full-torque-error-deg", "10"], None),
    ("--ease-steps 1 (one linear move per pose, the thesis' way)", ["--ease-steps", "1"], None),
    ("description 1.25° (planner told)", [], 1.25),
    ("description 2.5° (planner told)", [], 2.5),
    ("description 6° (planner told)", [], 6.0),
    ("description 7° (planner told)", [], 7.0),
    ("description 7.5° (planner told)", [], 7.5),
    ("description 10° (planner told)", [], 10.0),
    ("--friction 0.5", ["--friction", "0.5"], None),
    ("--friction 0.6", ["--friction", "0.6"], None),
    ("--friction 1.0", ["--friction", "1.0"], None),
    ("--mass-scale 0.8", ["--mass-scale", "0.8"], None),
    ("--mass-scale 0.9", ["--mass-scale", "0.9"], None),
    ("--mass-scale 1.1", ["--mass-scale", "1.1"], None),
    ("--mass-scale 1.2", ["--mass-scale", "1.2"], None),
]


def verdict_of(path):
    with open(path, "rb") as f:
        for _, _, message in make_reader(f).iter_messages(topics=["/sim/verdict"]):
            return json.loads(message.data)
    return None


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("kokone")
    parser.add_argument("--cycles", type=int, default=20)
    parser.add_argument("--out", default=None)
    args = parser.parse_args()
    out = args.out or tempfile.mkdtemp(prefix="kokone-sweep-")
    os.makedirs(out, exist_ok=True)
    robot = json.loads(subprocess.run([args.kokone, "robot"], check=True, capture_output=True, text=True).stdout)
    print("| flags | exit | Kokone | MuJoCo | largest tilt Kokone / MuJoCo | largest torque ÷ stall | foot slip | hip travel (planned) | CoP inside support |")
    print("|---|---:|---|---|---:|---:|---:|---:|---:|")
    disagree = 0
    for i, (label, flags, description_deg) in enumerate(ROWS):
        recording = os.path.join(out, f"row{i}.mcap")
        command = [args.kokone, "walk", "--sim", "--solver", "analytic", "--cycles", str(args.cycles), "--out", recording]
        if description_deg is not None:
            changed = json.loads(json.dumps(robot))
            changed["servo_model"]["full_torque_error_rad"] = math.radians(description_deg)
            path = os.path.join(out, f"robot{i}.json")
            with open(path, "w") as f:
                json.dump(changed, f)
            command += ["--robot", path]
        run = subprocess.run(command + flags, capture_output=True, text=True)
        if run.returncode not in (0, 4):
            reason = run.stderr.strip().splitlines()[-1].removeprefix("kokone: error: ")
            print(f"| {label} | {run.returncode} | refused: {reason} | – | – | – | – | – | – |")
            continue
        v = verdict_of(recording)
        _, _, m = check_sim_mujoco.simulate(recording, 2.0)
        kokone = f"**fell at {v['fell_at_s']:.1f} s**" if v["fell"] else "stood"
        mujoco = f"**fell at {m['mujoco_fell_at_s']:.1f} s**" if m["mujoco_fell_at_s"] is not None else "stood"
        disagree += v["fell"] != (m["mujoco_fell_at_s"] is not None)
        travel = f"{v['hip_travel_m'][0] * 100:.1f} cm ({v['planned_hip_travel_m'][0] * 100:.1f})"
        print(
            f"| {label} | {run.returncode} | {kokone} | {mujoco} | "
            f"{math.degrees(v['max_tilt_rad']):.1f}° / {m['mujoco_max_tilt_deg']:.1f}° | "
            f"{v['max_torque_ratio'] * 100:.0f}% ({v['max_torque_joint']}) | {v['max_foot_slip_m'] * 1000:.1f} mm | "
            f"{travel} | {v['cop_inside_fraction'] * 100:.0f}% |"
        )
        sys.stdout.flush()
    sys.exit(1 if disagree else 0)


if __name__ == "__main__":
    main()
