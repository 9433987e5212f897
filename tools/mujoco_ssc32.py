#!/usr/bin/env python3
"""A MuJoCo Kokone behind an SSC-32 on a pseudo-terminal: the closed loop in a second engine.

The robot of `kokone urdf` (masses and inertias as kokone-sim uses them) stands on a floor in
MuJoCo (the bodies, contacts and servo model of tools/check_sim_mujoco.py); this script is the
board: it reads the SSC-32 bytes an unchanged `kokone walk --port PTY` writes, moves the servos
in 20 ms frames as an SSC-32 does (group moves over T, the first move of a servo at once), answers
`Q` with `.`/`+`, `VER`, and `VA`…`VH` with the counts of the robot description's sensors computed
from MuJoCo's own accelerometer and gyro sensor elements at the IMU's place, through the same
transfer functions (front end, seeded noise, bandwidth) and an 8-bit board (counts of 5/256 V, a
filter settled in 8 ms, the first read of a pin invalid). Nothing of kokone-sim is used: the
physics, the board and the sensors are this file's and MuJoCo's.

It runs in real time (1 ms steps paced to the wall clock). Conditions, told to nobody else:
--slope-deg PITCH[,ROLL], --push T,FX,FY,DURATION (newtons on the hip, world frame),
--servo-full-torque-error-deg, --mass-scale, --friction, --initial-pitch-deg, --joint-offsets-rad
JSON (kokone-sim's drawn offsets, from its /sim/verdict), --sensor-delay-s.

Usage:
  mujoco_ssc32.py --pty-file PATH [--duration-s S] [conditions]   # prints the pty path into PATH
  mujoco_ssc32.py --replay RECORDING [--replies] [--duration-s S] [conditions] # lock-step, the recording's bytes
Times (--duration-s, the push's T) count from the first byte received (on a pty, the session's
start); lock-step, from the recording's zero (the session's start). When the duration is
over (or on SIGTERM) it prints its verdict as JSON on stdout: whether the
robot fell (hip tilt beyond 45° or the torso or a shin on the floor) and when, the largest tilt,
the bytes received, the queries answered.
"""

import argparse
import collections
import json
import math
import os
import select
import signal
import subprocess
import sys
import termios
import time
import tty

import mujoco
import numpy as np

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from check_sim_mujoco import FLOOR, SHIN, SOLE, TORSO, build, place  # noqa: E402

FRAME_S = 0.020
VOLTS_PER_COUNT = 5.0 / 256.0
BOARD_TAU_S = 0.008 / math.log(256.0)
FALL_TILT_RAD = math.radians(45.0)


class Board:
    """An SSC-32's servo frames and inputs, written from its manual (not kokone-ssc32's code)."""

    def __init__(self, inputs=8):
        self.channels = {}  # ch -> [from_us, to_us, start_s, duration_s]
        self.line = bytearray()
        self.inputs = inputs
        self.analog_mode = [False] * 8
        self.pin_v = [5.0] * 8
        self.queries = 0
        self.received = 0

    def frame_of(self, t):
        return math.floor(t / FRAME_S + 1e-9) * FRAME_S

    def pulse(self, ch, t):
        c = self.channels.get(ch)
        if c is None:
            return None
        a, b, start, dur = c
        f = self.frame_of(t)
        if f < start - 1e-9:
            return a
        if f + FRAME_S >= start + dur - 1e-9:
            return b
        return a + (b - a) * (f + FRAME_S - start) / dur

    def moving(self, t):
        f = self.frame_of(t)
        return any(f < s - 1e-9 or f + FRAME_S < s + d - 1e-9 for _, _, s, d in self.channels.values())

    def receive(self, data, t, counts):
        """Bytes in at time t; returns the answer bytes. `counts()` gives the analog counts now."""
        out = bytearray()
        self.received += len(data)
        for byte in data:
            if byte == 27:
                self.line.clear()
            elif byte == 13:
                out += self.execute(self.line.decode("ascii", "replace").upper(), t, counts)
                self.line.clear()
            else:
                self.line.append(byte)
        return bytes(out)

    def execute(self, text, t, counts):
        out = bytearray()
        moves, move_time = [], None
        words = text.replace("\n", " ").split()
        # Servo moves: #<ch>P<pw>[S<spd>]...[T<ms>]; queries: Q, VER, V<x>, <x>, <x>L.
        flat = "".join(words) if text.startswith("#") else None
        if flat is not None:
            k = 0
            while k < len(flat):
                if flat[k] == "#":
                    j = k + 1
                    while j < len(flat) and flat[j].isdigit():
                        j += 1
                    ch = int(flat[k + 1:j])
                    if flat[j] != "P":
                        return out
                    m = j + 1
                    while m < len(flat) and flat[m].isdigit():
                        m += 1
                    moves.append((ch, int(flat[j + 1:m])))
                    k = m
                    if k < len(flat) and flat[k] == "S":
                        m = k + 1
                        while m < len(flat) and flat[m].isdigit():
                            m += 1
                        k = m
                elif flat[k] == "T":
                    m = k + 1
                    while m < len(flat) and flat[m].isdigit():
                        m += 1
                    move_time = int(flat[k + 1:m]) / 1000.0
                    k = m
                else:
                    return out
            start = self.frame_of(t) + FRAME_S
            for ch, pw in moves:
                now = self.pulse(ch, t)
                if now is None:
                    self.channels[ch] = [float(pw), float(pw), start, 0.0]
                else:
                    self.channels[ch] = [now, float(pw), start, move_time or 0.0]
            return out
        for w in words:
            if w == "Q":
                out += b"+" if self.moving(t) else b"."
            elif w == "VER":
                out += b"SSC32-MUJOCO\r"
            elif len(w) == 2 and w[0] == "V" and w[1] in "ABCDEFGH":
                k = "ABCDEFGH".index(w[1])
                if k >= self.inputs:
                    return bytes()
                self.queries += 1
                if not self.analog_mode[k]:
                    self.analog_mode[k] = True
                    out.append(0)
                else:
                    out.append(counts()[k])
            elif w.rstrip("L") in list("ABCDEFGH"):
                out += b"1"
        return bytes(out)


def signal_v(sd, acc, gyro):
    """A sensor's output, volts, before noise and bandwidth: its axis of the specific force or
    the angular velocity, clipped to its range, through its zero and sensitivity."""
    value = float(np.dot(acc if sd["kind"] == "specific_force" else gyro, sd["axis"]))
    return sd["zero_v"] + sd["volts_per_unit"] * max(-sd["range"], min(sd["range"], value))


def numbers(text, n_min, n_max):
    v = [float(x) for x in text.split(",")]
    if not n_min <= len(v) <= n_max:
        raise SystemExit(f"expected {n_min}..{n_max} numbers: {text}")
    return v


def kokone_json(kokone, *args):
    return subprocess.run([kokone, *args], capture_output=True, check=True, text=True).stdout


def arguments(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--kokone", default=os.environ.get("KOKONE", "kokone"))
    mode = ap.add_mutually_exclusive_group(required=True)
    mode.add_argument("--pty-file", help="serve a pty (real time) and write its path here")
    mode.add_argument("--replay", metavar="RECORDING", help="lock-step: feed a recording's /ssc32/tx bytes at their times (no pty, no clock)")
    ap.add_argument("--duration-s", type=float, default=60.0)
    ap.add_argument("--slope-deg", default="0")
    ap.add_argument("--push")
    ap.add_argument("--servo-full-torque-error-deg", type=float)
    ap.add_argument("--mass-scale", type=float, default=1.0)
    ap.add_argument("--friction", type=float, default=0.8)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--initial-pitch-deg", type=float, default=0.0, help="start leaning forward about the soles' front edge")
    ap.add_argument("--joint-offsets-rad", default="{}",
                    help="JSON {joint: rad}: each servo turns to its pulse's angle plus this (kokone-sim's /sim/verdict joint_offsets_rad)")
    ap.add_argument("--sensor-delay-s", type=float, default=0.0, help="the sensors' signals reach the pins this late")
    ap.add_argument("--replies", action="store_true", help="lock-step: the verdict lists every answer the board gave, [time s, bytes]")
    a = ap.parse_args(argv)
    if a.replies and not a.replay:
        ap.error("--replies goes with --replay (a pty session records its replies itself, on /ssc32/rx)")
    return a


class Robot:
    """The MuJoCo Kokone, its servos driven by a Board's pulses, its sensors on the Board's pins."""

    def __init__(self, a):
        description = json.loads(kokone_json(a.kokone, "robot"))
        calibration = json.loads(kokone_json(a.kokone, "calibration"))
        urdf = kokone_json(a.kokone, "urdf")
        s = description["servo_model"]
        self.servo = servo = {
            "stall_torque_n_m": s["stall_torque_n_m"],
            "full_torque_error_rad": math.radians(a.servo_full_torque_error_deg) if a.servo_full_torque_error_deg else s["full_torque_error_rad"],
            "no_load_speed_rad_s": s["speed_rad_per_s"],
            "deadband_rad": s.get("deadband_rad", 0.0),
            "damping_n_m_s_per_rad": s.get("damping_n_m_s_per_rad", 0.0),
            "rotor_inertia_kg_m2": s.get("rotor_inertia_kg_m2", 0.0),
        }
        names = [j["name"] for side in ("right", "left") for j in description["legs"][side]["joints"]]
        names += [j["name"] for j in description["other_joints"] if j.get("link")]
        options = {"friction": a.friction, "mass_scale": a.mass_scale, "servo": servo}
        # The IMU's sensor elements: MuJoCo's accelerometer (specific force) and gyro at its place.
        self.sensors = sensors = description.get("sensors", [])
        pos = sensors[0]["position_m"] if sensors else [0, 0, 0]

        def imu(spec):
            site = spec.body("hip").add_site(name="imu", pos=pos)
            for name, kind in (("imu_acc", mujoco.mjtSensor.mjSENS_ACCELEROMETER), ("imu_gyro", mujoco.mjtSensor.mjSENS_GYRO)):
                spec.add_sensor(name=name, type=kind, objtype=mujoco.mjtObj.mjOBJ_SITE, objname=site.name)

        self.model = model = build(urdf, description, options, names, imu)
        self.data = data = mujoco.MjData(model)
        pitch, roll = (numbers(a.slope_deg, 1, 2) + [0.0])[:2]
        up = rotate_y(math.radians(pitch)) @ rotate_x(-math.radians(roll)) @ np.array([0.0, 0.0, 1.0])
        model.opt.gravity[:] = -9.81 * up
        neutral = {j["name"]: j["neutral_rad"] for side in ("right", "left") for j in description["legs"][side]["joints"]}
        neutral.update({j["name"]: j["neutral_rad"] for j in description["other_joints"]})
        place(model, data, [neutral[n] for n in names], names, math.radians(a.initial_pitch_deg), description["foot"])
        self.push = numbers(a.push, 4, 4) if a.push else None
        self.servos = {c["channel"]: c for c in calibration["servos"] if c["joint"] in names}
        self.index = {n: k for k, n in enumerate(names)}
        self.qadr = [model.jnt_qposadr[model.joint(n).id] for n in names]
        self.vadr = [model.jnt_dofadr[model.joint(n).id] for n in names]
        self.hip = model.body("hip").id
        self.acc_adr = model.sensor_adr[model.sensor("imu_acc").id]
        self.gyro_adr = model.sensor_adr[model.sensor("imu_gyro").id]
        self.kp = servo["stall_torque_n_m"] / servo["full_torque_error_rad"]
        self.commanded = np.array([neutral[n] for n in names])
        try:
            offsets = json.loads(a.joint_offsets_rad)
            if not isinstance(offsets, dict):
                raise ValueError("not an object")
            offsets = {n: float(v) for n, v in offsets.items()}
        except (ValueError, TypeError) as e:
            raise SystemExit(f"--joint-offsets-rad: {e}; give a JSON object {{joint: radians}}")
        unknown = sorted(set(offsets) - set(names))
        if unknown or not all(math.isfinite(v) for v in offsets.values()):
            raise SystemExit(f"--joint-offsets-rad: no joint {', '.join(unknown)} in the robot" if unknown
                             else "--joint-offsets-rad: every offset must be a finite number of radians")
        self.offsets = np.array([offsets.get(n, 0.0) for n in names])
        if not (math.isfinite(a.sensor_delay_s) and 0.0 <= a.sensor_delay_s <= 0.5):
            raise SystemExit(f"--sensor-delay-s {a.sensor_delay_s}: give 0 to 0.5 s")
        # The sensors' signals after their bandwidth, `delay_steps` steps late (a full line at start).
        self.delay_steps = int(round(a.sensor_delay_s / model.opt.timestep))
        self.delayed = None
        self.board = Board(8 if calibration.get("board") == "ssc32u" else 4)
        self.rng = np.random.default_rng(a.seed)
        self.out_v = {}
        self.dt = model.opt.timestep
        self.floor = [g for g in range(model.ngeom) if model.geom_contype[g] == FLOOR][0]
        self.body_geoms = {g for g in range(model.ngeom) if model.geom_contype[g] in (SHIN, TORSO)}
        self.max_tilt, self.fell_at, self.n = 0.0, None, 0
        # The hip every 0.1 s of the walk: time, x, y (m), heading (rad).
        self.path = []
        # Lock-step with --replies: every answer, (time s, bytes).
        self.replies = []

    @property
    def t(self):
        return self.n * self.dt

    def counts(self):
        return [int(min(255, max(0, math.floor(v / VOLTS_PER_COUNT)))) for v in self.board.pin_v]

    def receive(self, data_in):
        return self.board.receive(data_in, self.t, self.counts)

    def step(self, since_s):
        """One physics step; `since_s` is the time from the first byte (the push's clock)."""
        model, data, board, servo, t = self.model, self.data, self.board, self.servo, self.t
        for ch, c in self.servos.items():
            p = board.pulse(ch, t)
            if p is not None:
                j = self.index[c["joint"]]
                self.commanded[j] = (p - c["zero_pulse_width_us"]) / (c["direction"] * c["us_per_rad"]) + self.offsets[j]
        q, w = data.qpos[self.qadr], data.qvel[self.vadr]
        e = self.commanded - q
        wanted = np.where(np.abs(e) > servo["deadband_rad"], self.kp * e, 0.0) - servo["damping_n_m_s_per_rad"] * w
        avail = np.where(e * w > 0, servo["stall_torque_n_m"] * np.clip(1 - np.abs(w) / servo["no_load_speed_rad_s"], 0.05, 1.0), servo["stall_torque_n_m"])
        data.ctrl[:] = np.clip(wanted, -avail, avail)
        data.xfrc_applied[self.hip, :] = 0.0
        push = self.push
        if push and push[0] <= since_s < push[0] + push[3]:
            data.xfrc_applied[self.hip, 0:2] = push[1:3]
        mujoco.mj_step(model, data)
        self.n += 1
        dt = self.dt
        # The sensors: MuJoCo's values through each axis's transfer function onto its pin.
        acc = data.sensordata[self.acc_adr:self.acc_adr + 3]
        gyro = data.sensordata[self.gyro_adr:self.gyro_adr + 3]
        for sd in self.sensors:
            k = "ABCDEFGH".index(sd["input"])
            v = signal_v(sd, acc, gyro)
            v += sd["noise_density"] * math.sqrt(0.5 / dt) * sd["volts_per_unit"] * self.rng.standard_normal()
            alpha = 1 - math.exp(-2 * math.pi * sd["bandwidth_hz"] * dt)
            self.out_v[k] = v if k not in self.out_v else self.out_v[k] + alpha * (v - self.out_v[k])
        if self.delayed is None:
            # Powered long before the session: the line starts full of what the sensors read
            # at rest where the robot was placed (gravity in the IMU's frame, no rotation) —
            # not of the first step's, taken while the contacts first load.
            self.delayed = collections.deque([self.at_rest()] * self.delay_steps)
        self.delayed.append(dict(self.out_v))
        late = self.delayed.popleft()
        for k, v in late.items():
            board.pin_v[k] += (1 - math.exp(-dt / BOARD_TAU_S)) * (min(5.0, max(0.0, v)) - board.pin_v[k])
        n = self.n
        if n % 10 == 0:
            if n % 20 == 0:
                qw, qx, qy, qz = data.qpos[3:7]
                yaw = math.atan2(2 * (qw * qz + qx * qy), 1 - 2 * (qy * qy + qz * qz))
                self.path.append([round(since_s, 4), float(data.qpos[0]), float(data.qpos[1]), yaw])
            x, y = data.qpos[4], data.qpos[5]
            tilt = math.acos(max(-1.0, min(1.0, 1 - 2 * (x * x + y * y))))
            self.max_tilt = max(self.max_tilt, tilt)
            touching = any({c.geom1, c.geom2} & self.body_geoms and self.floor in (c.geom1, c.geom2) for c in data.contact[: data.ncon])
            if self.fell_at is None and (tilt > FALL_TILT_RAD or touching):
                self.fell_at = since_s

    def at_rest(self):
        """Each pin's sensor signal (before the board) for the robot still as it stands now."""
        acc = self.data.xmat[self.hip].reshape(3, 3).T @ -self.model.opt.gravity
        return {"ABCDEFGH".index(sd["input"]): signal_v(sd, acc, np.zeros(3)) for sd in self.sensors}

    def verdict(self):
        return {
            "fell": self.fell_at is not None,
            "fell_at_s": self.fell_at,
            "max_tilt_deg": math.degrees(self.max_tilt),
            "simulated_s": self.t,
            "bytes_received": self.board.received,
            "analog_reads": self.board.queries,
            "hip_path": self.path,
            **({"replies": self.replies} if self.replies else {}),
        }


def serve(a, robot):
    """Real time on a pty: the session's bytes as they arrive, answers at once."""
    master, slave = os.openpty()
    tty.setraw(slave)
    attrs = termios.tcgetattr(slave)
    termios.tcsetattr(slave, termios.TCSANOW, attrs)
    with open(a.pty_file, "w") as f:
        f.write(os.ttyname(slave) + "\n")
    stop = []
    signal.signal(signal.SIGTERM, lambda *_: stop.append(1))
    first_byte_s = None
    created = started = time.perf_counter()
    while not stop:
        t = robot.t
        if first_byte_s is not None and t > first_byte_s + a.duration_s:
            break
        if first_byte_s is None and time.perf_counter() - created > 120.0:
            break
        # Real time: step until the simulation has caught up with the clock; meanwhile, serve.
        # Bytes are served at every step, also while catching up: an answer is never held back.
        wall = time.perf_counter() - started
        wait = max(0.0, t - wall)
        r, _, _ = select.select([master], [], [], min(wait, 0.0005))
        if r:
            try:
                data_in = os.read(master, 4096)
            except OSError:
                data_in = b""
            if data_in and first_byte_s is None:
                first_byte_s = t
            answer = robot.receive(data_in)
            if answer:
                os.write(master, answer)
        if first_byte_s is None:
            # The physics starts with the session, as kokone-sim's does: until the first byte
            # the robot stands where it was placed and the clock waits.
            started = time.perf_counter()
            continue
        if time.perf_counter() - started < t:
            continue
        robot.step(t - first_byte_s)


def replay(a, robot):
    """Lock-step: a recording's /ssc32/tx bytes at their log times (from the first byte), the
    physics stepped in between; answers are dropped (the recording's session did not hear them)."""
    from mcap.reader import make_reader

    sent = []
    try:
        with open(a.replay, "rb") as f:
            for _, _, m in make_reader(f).iter_messages(topics=["/ssc32/tx"]):
                sent.append((m.log_time / 1e9, bytes(json.loads(m.data)["bytes"])))
    except Exception as e:  # noqa: BLE001 - any reader error is the file's: one line, exit 1
        raise SystemExit(f"{a.replay}: cannot read its /ssc32/tx ({type(e).__name__}: {e}); give a Kokone recording")
    if not sent:
        raise SystemExit(f"{a.replay}: no /ssc32/tx bytes to replay")
    # A recording's times are the session's clock, whose zero is where kokone-sim's physics
    # starts (and the built-in emulator's clock); each /ssc32/tx message is logged when its last
    # byte has gone out at the baud rate, when a board acts on it. The session's first frame goes
    # out at its start and is logged 14.5 ms later: fed at its time, as kokone-sim's board takes
    # it (until 2026-12-18 the times counted from that first message, every byte 14.5 ms early
    # against the physics).
    for when, data_in in sent:
        while robot.t < when - 1e-12:
            robot.step(robot.t)
        answer = robot.receive(data_in)
        if answer and a.replies:
            robot.replies.append([round(robot.t, 6), list(answer)])
    while robot.t < a.duration_s:
        robot.step(robot.t)


def main():
    a = arguments()
    robot = Robot(a)
    (serve if a.pty_file else replay)(a, robot)
    print(json.dumps(robot.verdict()))


def rotate_x(a):
    c, s = math.cos(a), math.sin(a)
    return np.array([[1, 0, 0], [0, c, -s], [0, s, c]])


def rotate_y(a):
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, 0, s], [0, 1, 0], [-s, 0, c]])


if __name__ == "__main__":
    main()
