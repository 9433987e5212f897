#!/usr/bin/env python3
"""The steering table of BENCHMARKS.md: each steered walk (a command file) in kokone-sim and in
MuJoCo in the loop (tools/mujoco_ssc32.py behind an unchanged `kokone walk --port PTY`), open
and closed loop (--balance): did it stand, the speeds reached over each command's steady part,
where it ended. kokone-sim's figures come from /sim/state (tools/steer_figures.py), MuJoCo's
from its own hip path.

    tools/steer_table.py --kokone PATH [--cases NAME,…] [--engines sim,mujoco] [--loops open,closed]
                         [--hip-height-m H] [--step-time-s T]
"""
import argparse, json, math, os, subprocess, sys, tempfile, time

HERE = os.path.dirname(os.path.abspath(__file__))
STEADY_FROM_S = 1.5
# The speeds are measured over whole strides (two steps): the hip sways a centimetre or two from
# side to side each step, and a window that ends half a stride off adds that sway.
# The walk's defaults, from the file `tests/trial.rs` holds equal to them: the step time, and the
# time the hip is lowered before the walk.
_DEFAULTS = json.load(open(os.path.join(HERE, "..", "docs", "default-walk.json")))["zmp"]
STEP_TIME_S = _DEFAULTS["footsteps"]["step_time_s"]
LOWER_S = _DEFAULTS["lower_s"]


def square():
    c, t = [], 0.0
    for _ in range(4):
        c.append([t, 0.05, 0.0, 0.0]); t += 20.0
        # 15.5°/s for 6 s: with the rise of the turning rate, 90° as planned.
        c.append([t, 0.0, 0.0, 0.27089]); t += 6.0
    return c + [[t, 0.0, 0.0, 0.0]]


CASES = {
    "forward 5 cm/s": [[0, 0.05, 0, 0], [6, 0, 0, 0]],
    "backward 3 cm/s": [[0, -0.03, 0, 0], [6, 0, 0, 0]],
    "sideways left 2 cm/s": [[0, 0, 0.02, 0], [6, 0, 0, 0]],
    "sideways right 2 cm/s": [[0, 0, -0.02, 0], [6, 0, 0, 0]],
    "turn left 15°/s": [[0, 0, 0, math.radians(15)], [6, 0, 0, 0]],
    "turn right 20°/s": [[0, 0, 0, -math.radians(20)], [6, 0, 0, 0]],
    "1 m square": square(),
}


def figures(path, commands, stride_s):
    """Speeds over each command's steady part and the end, from a hip path [(t, x, y, yaw)]
    whose time starts with the session."""
    yaws = [path[0][3]]
    for p in path[1:]:
        yaws.append(yaws[-1] + (p[3] - yaws[-1] + math.pi) % (2 * math.pi) - math.pi)
    def at(t):
        return min(range(len(path)), key=lambda i: abs(path[i][0] - t))
    segs = []
    for i, c in enumerate(commands):
        start = LOWER_S + c[0]
        end = LOWER_S + commands[i + 1][0] if i + 1 < len(commands) else path[-1][0]
        if end - start <= STEADY_FROM_S + 0.5 or not any(c[1:]):
            continue
        strides = math.floor((end - start - STEADY_FROM_S) / stride_s + 1e-9)
        k0, k1 = at(start + STEADY_FROM_S), at(start + STEADY_FROM_S + strides * stride_s)
        dt = path[k1][0] - path[k0][0]
        h = yaws[k0]
        dx, dy = path[k1][1] - path[k0][1], path[k1][2] - path[k0][2]
        segs.append(((math.cos(h) * dx + math.sin(h) * dy) / dt, (-math.sin(h) * dx + math.cos(h) * dy) / dt,
                     math.degrees(yaws[k1] - yaws[k0]) / dt))
    end = (math.hypot(path[-1][1] - path[0][1], path[-1][2] - path[0][2]),
           math.degrees((yaws[-1] - yaws[0] + math.pi) % (2 * math.pi) - math.pi))
    return segs, end


def run_sim(kokone, d, name, file, balance):
    out = os.path.join(d, name + ".mcap")
    subprocess.run([kokone, "walk", "--gait", "zmp", "--solver", "analytic", "--sim", "--commands", file, *balance, "--out", out],
                   capture_output=True, text=True)
    f = subprocess.run([sys.executable, os.path.join(HERE, "steer_figures.py"), out], capture_output=True, text=True)
    d = json.loads(f.stdout)
    # steer_figures measures in the same way; take its path through the mcap reader again.
    from mcap.reader import make_reader
    path = []
    with open(out, "rb") as fh:
        for _, _, m in make_reader(fh).iter_messages(topics=["/sim/state"]):
            s = json.loads(m.data)
            x, y, z, w = s["hip_orientation_xyzw"]
            path.append((s["time_s"], s["hip_position_m"][0], s["hip_position_m"][1], math.atan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z))))
    return d["fell"], d["max_tilt_deg"], path


def run_mujoco(kokone, d, name, file, balance, duration_s):
    pty_file = os.path.join(d, name + ".pty")
    out = os.path.join(d, name + "-mj.mcap")
    if os.path.exists(pty_file):
        os.remove(pty_file)
    board = subprocess.Popen([sys.executable, os.path.join(HERE, "mujoco_ssc32.py"), "--pty-file", pty_file,
                              "--duration-s", str(duration_s)], stdout=subprocess.PIPE, text=True, env=dict(os.environ, KOKONE=kokone))
    for _ in range(300):
        if os.path.exists(pty_file) and open(pty_file).read().strip():
            break
        time.sleep(0.05)
    pty = open(pty_file).read().strip()
    subprocess.run([kokone, "walk", "--gait", "zmp", "--solver", "analytic", "--commands", file, *balance, "--port", pty, "--out", out],
                   capture_output=True, text=True)
    v = json.loads(board.communicate(timeout=duration_s + 120)[0])
    if not v["hip_path"]:
        raise SystemExit(f"{name}: the MuJoCo board got no session")
    return v["fell"], v["max_tilt_deg"], [tuple(p) for p in v["hip_path"]]


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--kokone", default=os.environ.get("KOKONE", "kokone"))
    ap.add_argument("--cases", default=",".join(CASES))
    ap.add_argument("--engines", default="sim,mujoco")
    ap.add_argument("--loops", default="open,closed")
    ap.add_argument("--hip-height-m", help="the walk's hip height (default: the steered walk's)")
    ap.add_argument("--step-time-s", type=float, help=f"the walk's step time (default: the walk's, {STEP_TIME_S} s)")
    a = ap.parse_args()
    rows = []
    with tempfile.TemporaryDirectory() as d:
        for case in a.cases.split(","):
            commands = CASES[case]
            file = os.path.join(d, "c.json")
            json.dump([{"t_s": c[0], "vx_m_s": c[1], "vy_m_s": c[2], "wz_rad_s": c[3]} for c in commands], open(file, "w"))
            for engine in a.engines.split(","):
                for loop, balance in (("open", []), ("closed", ["--balance"])):
                    if loop not in a.loops.split(","):
                        continue
                    if a.hip_height_m:
                        balance = balance + ["--hip-height-m", a.hip_height_m]
                    if a.step_time_s:
                        balance = balance + ["--step-time-s", str(a.step_time_s)]
                    if engine == "sim":
                        fell, tilt, path = run_sim(a.kokone, d, "s", file, balance)
                    else:
                        fell, tilt, path = run_mujoco(a.kokone, d, "m", file, balance, commands[-1][0] + LOWER_S + 4.0)
                    segs, end = figures(path, commands, 2 * (a.step_time_s or STEP_TIME_S))
                    speeds = "; ".join(f"{s[0] * 100:+.1f}, {s[1] * 100:+.1f} cm/s, {s[2]:+.1f}°/s" for s in segs)
                    row = f"| {case} | {'kokone-sim' if engine == 'sim' else 'MuJoCo'} | {loop} | {'FELL' if fell else 'stood'} | {tilt:.1f}° | {speeds if not fell else '—'} | {end[0] * 100:.1f} cm, {end[1]:+.1f}° |"
                    print(row, flush=True)
                    rows.append(row)


if __name__ == "__main__":
    main()
