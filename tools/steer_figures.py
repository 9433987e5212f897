#!/usr/bin/env python3
"""The figures of a steered walk's recording, read with the Python `mcap` reader (not Kokone's):
what was asked (/cmd/velocity), what the simulated robot did (/sim/state: the hip's travel and
heading, from the start to the end and over the steady part of each command), and the verdict
(/sim/verdict). Prints one JSON object; exits 1 if the robot fell.

    tools/steer_figures.py RECORDING.mcap [--steady-from-s 1.5] [--stride-s 0.6]

`steady-from-s`: the part of each command's time the rates are measured over starts this long
after the command (the speeds rise per step and the first step waits half a second).
"""
import argparse
import json
import math
import sys

from mcap.reader import make_reader


def yaw_of(q):
    x, y, z, w = q
    return math.atan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z))


def unwrap(angles):
    out = [angles[0]]
    for a in angles[1:]:
        d = (a - out[-1] + math.pi) % (2 * math.pi) - math.pi
        out.append(out[-1] + d)
    return out


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("recording")
    ap.add_argument("--steady-from-s", type=float, default=1.5)
    ap.add_argument("--stride-s", type=float, default=0.6, help="two steps: the speeds are measured over whole strides")
    a = ap.parse_args()
    states, commands, verdict, walk_start_s = [], [], None, None
    with open(a.recording, "rb") as f:
        for _, ch, m in make_reader(f).iter_messages():
            if ch.topic == "/sim/state":
                states.append(json.loads(m.data))
            elif ch.topic == "/cmd/velocity":
                commands.append(json.loads(m.data))
            elif ch.topic == "/sim/verdict":
                verdict = json.loads(m.data)
            elif ch.topic == "/plan/footsteps" and walk_start_s is None:
                walk_start_s = json.loads(m.data)["walk_start_s"]
    if not states or verdict is None or walk_start_s is None:
        sys.exit(f"{a.recording}: not a simulated steered walk (no /sim/state, /sim/verdict or /plan/footsteps)")
    t = [s["time_s"] for s in states]
    yaw = unwrap([yaw_of(s["hip_orientation_xyzw"]) for s in states])
    pos = [s["hip_position_m"][:2] for s in states]

    def at(time_s):
        k = min(range(len(t)), key=lambda i: abs(t[i] - time_s))
        return k

    segments = []
    for i, c in enumerate(commands):
        start = walk_start_s + c["t_s"]
        end = walk_start_s + commands[i + 1]["t_s"] if i + 1 < len(commands) else t[-1]
        if end - start <= a.steady_from_s + 0.5 or not any(c["limited"]):
            continue
        # Whole strides (two steps): the hip's sway from side to side each step cancels.
        strides = math.floor((end - start - a.steady_from_s) / a.stride_s + 1e-9)
        k0, k1 = at(start + a.steady_from_s), at(start + a.steady_from_s + strides * a.stride_s)
        dt = t[k1] - t[k0]
        # The travel in the hip's heading frame at the segment's start.
        h = yaw[k0]
        dx, dy = pos[k1][0] - pos[k0][0], pos[k1][1] - pos[k0][1]
        segments.append({
            "asked": [c["vx_m_s"], c["vy_m_s"], c["wz_rad_s"]],
            "limited": c["limited"],
            "from_s": round(t[k0], 3),
            "to_s": round(t[k1], 3),
            "forward_m_s": (math.cos(h) * dx + math.sin(h) * dy) / dt,
            "sideways_m_s": (-math.sin(h) * dx + math.cos(h) * dy) / dt,
            "turn_deg_s": math.degrees(yaw[k1] - yaw[k0]) / dt,
        })
    end = {
        "travel_m": [pos[-1][0] - pos[0][0], pos[-1][1] - pos[0][1]],
        "distance_from_start_m": math.hypot(pos[-1][0] - pos[0][0], pos[-1][1] - pos[0][1]),
        "turned_deg": math.degrees(yaw[-1] - yaw[0]),
        "heading_error_deg": math.degrees((yaw[-1] - yaw[0] + math.pi) % (2 * math.pi) - math.pi),
    }
    out = {
        "recording": a.recording,
        "fell": verdict["fell"],
        "max_tilt_deg": math.degrees(verdict["max_tilt_rad"]),
        "segments": segments,
        "end": end,
    }
    print(json.dumps(out, indent=1))
    sys.exit(1 if verdict["fell"] else 0)


if __name__ == "__main__":
    main()
