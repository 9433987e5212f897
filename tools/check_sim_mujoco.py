#!/usr/bin/env python3
"""The simulator cross-checked by MuJoCo, a physics engine nobody here wrote.

For each recording made with `--sim`: the robot of its URDF attachment (masses and inertias as
Kokone's simulator uses them) is built in MuJoCo with a free base, a floor, the sole boxes, shin
capsules and torso box of kokone-sim, and the same servo model (stall torque on the motor's
torque-speed line, proportional band, deadband, damping, rotor inertia as armature); each servo
follows the commanded angle the recording's /sim/state holds (the SSC-32 board model's pulse at
that instant, through the calibration). MuJoCo steps at 1 ms; the contacts of the floor and the
soles are stiff (solref 5 ms, damping ratio 1: ~32 Hz, near rapier's 60 Hz floor contact; MuJoCo's
default 20 ms lets the loaded sole sink a few millimetres and rock). Its verdict (fell: the hip
tilted beyond 45 degrees or the torso or a shin touched the floor) must equal Kokone's, and the
largest tilts over the whole run must agree within the tolerance.

Usage: check_sim_mujoco.py [--tolerance-deg 2] RECORDING.mcap...
Prints one line per recording; exits 1 if any disagrees.
"""

import argparse
import json
import math
import sys
import time

import mujoco
import numpy as np
from mcap.reader import make_reader

FLOOR, SOLE, SHIN, TORSO = 1, 2, 4, 8
CONTACT_SOLREF = [0.005, 1.0]


def read(path):
    states, verdict, urdf, description = [], None, None, None
    with open(path, "rb") as f:
        reader = make_reader(f)
        for att in reader.iter_attachments():
            if att.name == "robot.urdf":
                urdf = att.data.decode()
        f.seek(0)
        for _, channel, message in make_reader(f).iter_messages(
            topics=["/sim/state", "/sim/verdict", "/robot/description"]
        ):
            d = json.loads(message.data)
            if channel.topic == "/sim/state":
                states.append(d)
            elif channel.topic == "/sim/verdict":
                verdict = d
            else:
                description = d
    if urdf is None or verdict is None or not states or description is None:
        raise SystemExit(f"{path}: not a simulated recording (needs robot.urdf, /robot/description, /sim/state, /sim/verdict)")
    return states, verdict, urdf, description


def build(urdf, description, options, names, extra=None, timestep_s=0.001):
    """The robot in MuJoCo; `extra(spec)` may add to it before it is compiled."""
    spec = mujoco.MjSpec.from_string(urdf)
    spec.option.timestep = timestep_s
    spec.option.integrator = mujoco.mjtIntegrator.mjINT_IMPLICITFAST
    friction = options["friction"]
    scale = options["mass_scale"]
    for body in spec.bodies:
        if body.mass > 0:
            body.mass = body.mass * scale
            body.inertia = [i * scale for i in body.inertia]
    spec.worldbody.add_geom(
        type=mujoco.mjtGeom.mjGEOM_PLANE, size=[2, 2, 0.1], friction=[friction, 0.005, 0.0001],
        contype=FLOOR, conaffinity=0, solref=CONTACT_SOLREF,
    )
    hip = spec.body("hip")
    hip.add_freejoint()
    hip.add_geom(type=mujoco.mjtGeom.mjGEOM_BOX, size=[0.04, 0.05, 0.06], pos=[0, 0, 0.075],
                 contype=TORSO, conaffinity=FLOOR, mass=0, density=0)
    foot = description["foot"]
    sole_half = [foot["length_m"] / 2, foot["width_m"] / 2, 0.002]
    centre = foot["sole_centre_in_foot_m"]
    for side in ["right", "left"]:
        spec.body(f"{side}_foot").add_geom(
            type=mujoco.mjtGeom.mjGEOM_BOX, size=sole_half, pos=[centre[0], centre[1], -sole_half[2]],
            friction=[friction, 0.005, 0.0001], contype=SOLE, conaffinity=FLOOR | SOLE, mass=0, density=0,
            solref=CONTACT_SOLREF,
        )
        a = description["legs"][side]["dh"][3]["a_m"]
        spec.body(f"{side}_leg_link4").add_geom(
            type=mujoco.mjtGeom.mjGEOM_CAPSULE, size=[0.011, abs(a) * 0.35, 0], pos=[-a / 2, 0, 0],
            quat=[math.cos(math.pi / 4), 0, math.sin(math.pi / 4), 0],
            contype=SHIN, conaffinity=FLOOR | SHIN, mass=0, density=0,
        )
    servo = options["servo"]
    for name in names:
        joint = spec.joint(name)
        joint.armature = servo["rotor_inertia_kg_m2"]
        joint.limited = mujoco.mjtLimited.mjLIMITED_FALSE
        spec.add_actuator(name=name, target=name, trntype=mujoco.mjtTrn.mjTRN_JOINT,
                          ctrllimited=mujoco.mjtLimited.mjLIMITED_FALSE, gear=[1, 0, 0, 0, 0, 0])
    if extra is not None:
        extra(spec)
    return spec.compile()


def place(model, data, neutral, names, pitch_rad, foot):
    """Neutral joints, the soles' bottom on the floor, tilted about the soles' front edge."""
    for name, q in zip(names, neutral):
        data.qpos[model.jnt_qposadr[model.joint(name).id]] = q
    data.qpos[0:3] = [0, 0, 0.5]
    data.qpos[3:7] = [1, 0, 0, 0]
    mujoco.mj_forward(model, data)
    soles = [g for g in range(model.ngeom) if model.geom_contype[g] == SOLE]
    bottom = min(data.geom_xpos[g][2] - model.geom_size[g][2] for g in soles)
    data.qpos[2] -= bottom
    if pitch_rad:
        edge_x = foot["sole_centre_in_foot_m"][0] + foot["length_m"] / 2
        c, s = math.cos(pitch_rad / 2), math.sin(pitch_rad / 2)
        data.qpos[3:7] = [c, 0, s, 0]
        p = np.array(data.qpos[0:3]) - [edge_x, 0, 0]
        rot = np.array([[math.cos(pitch_rad), 0, math.sin(pitch_rad)], [0, 1, 0], [-math.sin(pitch_rad), 0, math.cos(pitch_rad)]])
        data.qpos[0:3] = rot @ p + [edge_x, 0, 0]
    mujoco.mj_forward(model, data)


def simulate(path, tolerance_deg, timestep_s=0.001):
    states, verdict, urdf, description = read(path)
    options = verdict["options"]
    servo = options["servo"]
    names = states[0]["joint_names"]
    model = build(urdf, description, options, names, timestep_s=timestep_s)
    data = mujoco.MjData(model)
    neutral = {j["name"]: j["neutral_rad"] for side in ["right", "left"] for j in description["legs"][side]["joints"]}
    neutral.update({j["name"]: j["neutral_rad"] for j in description["other_joints"]})
    place(model, data, [neutral[n] for n in names], names, options["initial_pitch_rad"], description["foot"])
    times = np.array([s["time_s"] for s in states])
    commanded = np.array([s["commanded_rad"] for s in states])
    qadr = [model.jnt_qposadr[model.joint(n).id] for n in names]
    vadr = [model.jnt_dofadr[model.joint(n).id] for n in names]
    kp = servo["stall_torque_n_m"] / servo["full_torque_error_rad"]
    floor = [g for g in range(model.ngeom) if model.geom_contype[g] == FLOOR][0]
    body_geoms = {g for g in range(model.ngeom) if model.geom_contype[g] in (SHIN, TORSO)}
    max_tilt, fell_at = 0.0, None
    start = time.perf_counter()
    steps = int(round(verdict["duration_s"] / model.opt.timestep))
    for n in range(steps):
        t = n * model.opt.timestep
        k = min(np.searchsorted(times, t, side="right") - 1, len(times) - 1)
        target = commanded[max(k, 0)]
        q = data.qpos[qadr]
        w = data.qvel[vadr]
        e = target - q
        drive = np.abs(e) > servo["deadband_rad"]
        wanted = np.where(drive, kp * e, 0.0) - servo["damping_n_m_s_per_rad"] * w
        driving = e * w > 0
        avail = np.where(
            driving,
            servo["stall_torque_n_m"] * np.clip(1 - np.abs(w) / servo["no_load_speed_rad_s"], 0.05, 1.0),
            servo["stall_torque_n_m"],
        )
        data.ctrl[:] = np.clip(wanted, -avail, avail)
        mujoco.mj_step(model, data)
        if n % 10 == 9:
            x, y = data.qpos[4], data.qpos[5]
            tilt = math.acos(max(-1.0, min(1.0, 1 - 2 * (x * x + y * y))))
            max_tilt = max(max_tilt, tilt)
            touching = any(
                {c.geom1, c.geom2} & body_geoms and floor in (c.geom1, c.geom2) for c in data.contact[: data.ncon]
            )
            if fell_at is None and (tilt > verdict["fall_tilt_rad"] or touching):
                fell_at = t
    wall = time.perf_counter() - start
    fell = fell_at is not None
    kokone_tilt = math.degrees(verdict["max_tilt_rad"])
    mujoco_tilt = math.degrees(max_tilt)
    same = fell == verdict["fell"]
    # After a fall both tilts saturate near 90 degrees; the tolerance is for runs that stand.
    close = fell or abs(kokone_tilt - mujoco_tilt) <= tolerance_deg
    line = (
        f"{path}: Kokone {'fell at %.2f s' % verdict['fell_at_s'] if verdict['fell'] else 'stood'}, "
        f"largest tilt {kokone_tilt:.1f}°; MuJoCo {'fell at %.2f s' % fell_at if fell else 'stood'}, "
        f"largest tilt {mujoco_tilt:.1f}° ({verdict['duration_s'] / wall:.0f}× real time)"
    )
    result = {
        "kokone_fell_at_s": verdict["fell_at_s"] if verdict["fell"] else None,
        "kokone_max_tilt_deg": kokone_tilt,
        "mujoco_fell_at_s": fell_at,
        "mujoco_max_tilt_deg": mujoco_tilt,
        "mujoco_real_time_factor": verdict["duration_s"] / wall,
        "mujoco_wall_s": wall,
        "duration_s": verdict["duration_s"],
    }
    return same and close, line, result


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--tolerance-deg", type=float, default=2.0)
    parser.add_argument("recordings", nargs="+")
    args = parser.parse_args()
    failed = 0
    for path in args.recordings:
        ok, line, _ = simulate(path, args.tolerance_deg)
        print(("agree: " if ok else "DISAGREE: ") + line)
        failed += not ok
    sys.exit(1 if failed else 0)


if __name__ == "__main__":
    main()
