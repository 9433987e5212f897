#!/usr/bin/env python3
"""Candidates side by side in held-out random worlds, in kokone-sim and in MuJoCo in the loop.

    python3 tools/tune_compare.py --kokone PATH --worlds 20 --seed 99 NAME=PARAMS.json ...
                                  [--engine kokone-sim|mujoco|both] [--markdown]

kokone-sim: `kokone trial PARAMS.json --worlds N --seed S` (each world a whole session). MuJoCo:
each of those worlds walked again by an unchanged `kokone walk --gait zmp --params PARAMS.json
--port PTY` against tools/mujoco_ssc32.py (real time), with the world's servo stiffness, mass,
friction, slope, push, sensor delay and joint zero offsets (kokone-sim's draw for the world's
seed); the MuJoCo board has no trunk centre-of-mass offset, so its worlds lack that one (said in
the table). Also the nominal world in both.
"""
import argparse, json, math, os, subprocess, sys, tempfile

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, HERE)
import robustness  # noqa: E402

NOMINAL = {"servo_stiffness_scale": [1, 1], "mass_scale": [1, 1], "com_offset_max_m": 0, "friction": [0.8, 0.8],
           "slope_max_rad": 0, "push_max_n_s": 0, "joint_offset_max_rad": 0, "sensor_delay_s": [0, 0]}


def trial(kokone, params, worlds, seed, ranges=None):
    cmd = [kokone, "trial", params, "--worlds", str(worlds), "--seed", str(seed)]
    if ranges:
        cmd += ["--ranges", ranges]
    return json.loads(subprocess.run(cmd, capture_output=True, text=True, check=True).stdout)


def mujoco_flags(world_flags):
    """The world's flags the MuJoCo board takes (robustness.MUJOCO_TAKES: the joint offsets as
    kokone-sim draws them for the world's seed), as kokone walk flags."""
    f = world_flags.split(" ")
    out = []
    for k in range(0, len(f) - 1, 2):
        if f[k] in robustness.MUJOCO_TAKES:
            out += [f[k], f[k + 1]]
    return out


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--kokone", required=True)
    ap.add_argument("--worlds", type=int, default=20)
    ap.add_argument("--seed", type=int, default=99)
    ap.add_argument("--engine", choices=["kokone-sim", "mujoco", "both"], default="both")
    ap.add_argument("--markdown", action="store_true")
    ap.add_argument("candidates", nargs="+", help="NAME=PARAMS.json")
    a = ap.parse_args()
    rows = []
    with tempfile.TemporaryDirectory() as d:
        nominal = os.path.join(d, "nominal.json")
        json.dump(NOMINAL, open(nominal, "w"))
        for spec in a.candidates:
            name, params = spec.split("=", 1)
            row = {"name": name}
            nom = trial(a.kokone, params, 1, 1, nominal)["worlds"][0]
            row["sim nominal"] = ("stands (%.1f°, %.3f m/s)" % (math.degrees(nom["max_tilt_rad"]), nom["speed_m_s"])) if nom["stood"] else "**falls**"
            held = trial(a.kokone, params, a.worlds, a.seed)
            s = held["score"]
            tilt = max((w["max_tilt_rad"] for w in held["worlds"] if w["stood"]), default=0.0)
            row["sim held-out"] = "%d of %d (%.3f m/s, largest tilt standing %.1f°)" % (s["stood"], s["worlds"], s["speed_m_s"], math.degrees(tilt))
            # The same worlds with only what the MuJoCo board has, in kokone-sim: the figure
            # MuJoCo's column compares with.
            walk = ["--gait", "zmp", "--solver", "analytic", "--params", params]
            same = [robustness.run(a.kokone, walk + mujoco_flags(w["flags"])) for w in held["worlds"]]
            row["sim held-out, MuJoCo's conditions"] = "%d of %d" % (sum(1 for r in same if "error" not in r and not r["fell"]), len(same))
            if a.engine in ("mujoco", "both"):
                balance = json.load(open(params)).get("balance") is not None
                # The walk's own solver (the GA, seeded), as tools/robustness.py runs MuJoCo.
                walk = ["--gait", "zmp", "--params", params]
                r = robustness.run_mujoco(a.kokone, "zmp", walk)
                row["mujoco nominal"] = ("**falls at %.1f s**" % r["fell_at_s"]) if r.get("fell") else ("stands (%.1f°)" % r.get("max_tilt_deg", float("nan"))) if "error" not in r else r["error"]
                stood = 0
                for w in held["worlds"]:
                    r = robustness.run_mujoco(a.kokone, "zmp", walk + mujoco_flags(w["flags"]))
                    stood += 1 if ("error" not in r and not r["fell"]) else 0
                row["mujoco held-out"] = "%d of %d" % (stood, len(held["worlds"]))
                row["closed loop"] = "yes" if balance else "no"
            rows.append(row)
            print(json.dumps(row), file=sys.stderr)
    keys = [k for k in ["name", "closed loop", "sim nominal", "sim held-out", "sim held-out, MuJoCo's conditions", "mujoco nominal", "mujoco held-out"] if any(k in r for r in rows)]
    if a.markdown:
        print("| " + " | ".join(keys) + " |")
        print("|" + "---|" * len(keys))
        for r in rows:
            print("| " + " | ".join(str(r.get(k, "—")) for k in keys) + " |")
    else:
        print(json.dumps(rows, indent=1))


if __name__ == "__main__":
    main()
