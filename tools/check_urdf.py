#!/usr/bin/env python3
"""Parses Kokone's URDF with an independent parser (yourdfpy) and checks that its forward
kinematics matches `kokone fk` to 1e-9 m at a few joint configurations.

    python3 tools/check_urdf.py KOKONE_BINARY

Exit 0 when every frame of every configuration matches, 1 otherwise.
"""

import json
import subprocess
import sys
import tempfile

import numpy as np
import yourdfpy

CONFIGS_DEG = {
    "right": [[90, 90, 90, 0, 0, 0], [90, 90, 134, -64, 20, 0], [60, 110, 100, -30, -20, 35], [130, 50, 70, -85, 40, -40]],
    "left": [[90, 90, 113, -46, 23, 0], [120, 80, 60, -10, 10, -30], [50, 130, 130, -90, -40, 44]],
}


def quat_to_matrix(q):
    x, y, z, w = q["x"], q["y"], q["z"], q["w"]
    return np.array([
        [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
        [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
        [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
    ])


def main() -> int:
    kokone = sys.argv[1]
    with tempfile.NamedTemporaryFile(suffix=".urdf") as f:
        subprocess.run([kokone, "urdf", "--out", f.name], check=True)
        robot = yourdfpy.URDF.load(f.name, load_meshes=False, build_scene_graph=True)
    names = {side: [j for j in robot.actuated_joint_names if j.startswith(side + "_")] for side in CONFIGS_DEG}
    worst_m, worst_rot, checked = 0.0, 0.0, 0
    for side, configs in CONFIGS_DEG.items():
        for q_deg in configs:
            out = subprocess.run(
                [kokone, "fk", "--leg", side, "--joints-deg", ",".join(map(str, q_deg))],
                check=True, capture_output=True, text=True,
            )
            fk = json.loads(out.stdout)
            cfg = {name: np.radians(v) for name, v in zip([j["name"] for j in fk["joints"]], q_deg)}
            robot.update_cfg(cfg)
            for frame in fk["frames_in_hip"]:
                t = robot.get_transform(frame["name"], "hip")
                p = frame["position"]
                dp = np.linalg.norm(t[:3, 3] - np.array([p["x"], p["y"], p["z"]]))
                dr = np.abs(t[:3, :3] - quat_to_matrix(frame["orientation"])).max()
                worst_m, worst_rot = max(worst_m, dp), max(worst_rot, dr)
                checked += 1
    ok = worst_m < 1e-9 and worst_rot < 1e-9
    print(f"URDF vs kokone fk: {checked} frames, worst position error {worst_m:.3e} m, worst rotation-matrix error {worst_rot:.3e}: {'ok' if ok else 'MISMATCH'}")
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
