#!/usr/bin/env python3
"""The closed loop closed in MuJoCo: an unchanged `kokone walk --port PTY --balance` drives
tools/mujoco_ssc32.py (MuJoCo behind an SSC-32 on a pseudo-terminal, real time), and the sensor
counts of the two engines are compared.

Checks (exit 1 if any fails):
1. The balanced dynamic walk stands in MuJoCo, closed loop on every tick (no sensor fault), and
   every tick's reply came back in time.
2. The still stance before the walk starts (the first reading, 40 ms into the session): MuJoCo's
   five counts equal kokone-sim's (`--sim`) within 2 counts.
3. The same standing on a floor sloped 5° sideways (the trunk tilted 5° from gravity), at the
   first reading.
4. The stance held on that slope (`run --targets recordings/targets/stance-10s.json
   --balance`): the median of each count from 3 s to 9 s, settled, within 2 counts.
5. The board itself, open loop and lock-step: the dynamic walk's bytes as the built-in emulator
   took them, fed at their times to the MuJoCo board (`mujoco_ssc32.py --replay`), stand, with
   the largest tilt within 2° of kokone-sim's on the same walk — the board written from the
   manual moves the servos as kokone-ssc32's board model does.
6. A fall: the same stance started 20° forward about the soles' front edge, lock-step. Its
   session in kokone-sim (the balance gains 0, so its bytes do not depend on what its sensors
   read), at 1 ms physics steps, is fed at its times to the MuJoCo board (`--replay --replies`);
   the board's answers to the same queries at the same physics times are compared with
   kokone-sim's: the first reading (40 ms in, the robot already rotating) within 2 counts. The
   rest of the fall until the tilt passes 45°, and the same at kokone-sim's default 5 ms step,
   are printed, not checked.

Usage: check_mujoco_loop.py [--kokone PATH]
"""
import argparse, json, os, subprocess, sys, tempfile, time

from mcap.reader import make_reader

HERE = os.path.dirname(os.path.abspath(__file__))


def topic(path, name):
    with open(path, "rb") as f:
        return [json.loads(m.data) for _, _, m in make_reader(f).iter_messages(topics=[name])]


def standing(path):
    """The first reading: the stance held, 40 ms into the session (before the first step)."""
    return topic(path, "/sensors/imu")[0]["counts"]


def in_mujoco(kokone, d, name, walk, emulator, duration_s, command="walk"):
    pty_file = os.path.join(d, name + ".pty")
    out = os.path.join(d, name + ".mcap")
    env = dict(os.environ, KOKONE=kokone)
    board = subprocess.Popen([sys.executable, os.path.join(HERE, "mujoco_ssc32.py"), "--pty-file", pty_file,
                              "--duration-s", str(duration_s), *emulator], stdout=subprocess.PIPE, text=True, env=env)
    for _ in range(300):
        if os.path.exists(pty_file) and open(pty_file).read().strip():
            break
        time.sleep(0.05)
    else:
        board.kill()
        raise SystemExit("the MuJoCo board did not start")
    pty = open(pty_file).read().strip()
    run = subprocess.run([kokone, command, *walk, "--port", pty, "--out", out], capture_output=True, text=True)
    verdict = json.loads(board.communicate(timeout=duration_s + 60)[0])
    if run.returncode != 0:
        raise SystemExit(f"kokone {command} {' '.join(walk)} on MuJoCo: {run.stderr.strip().splitlines()[-1]}")
    return out, verdict


def in_kokone_sim(kokone, d, name, walk, command="walk"):
    out = os.path.join(d, name + ".mcap")
    # A simulated fall exits 1 (with the recording kept): the counts are what is compared.
    subprocess.run([kokone, command, *walk, "--sim", "--out", out], capture_output=True, text=True)
    return out


def readings(path):
    """(time s after the first reading, counts) of every reading: a session on the pty carries the
    wall clock, one in kokone-sim the virtual one; both read first 40 ms in."""
    with open(path, "rb") as f:
        r = [(m.log_time / 1e9, json.loads(m.data)["counts"])
             for _, _, m in make_reader(f).iter_messages(topics=["/sensors/imu"])]
    return [(t - r[0][0], c) for t, c in r]


def settled(path, from_s, to_s):
    """Each count's median over the readings from `from_s` to `to_s`."""
    window = [c for t, c in readings(path) if from_s <= t <= to_s]
    if not window:
        raise SystemExit(f"{path}: no reading between {from_s} and {to_s} s")
    return [sorted(col)[len(col) // 2] for col in zip(*window)]


def med(v):
    return sorted(v)[len(v) // 2]


def gap(a, b):
    return max(abs(x - y) for x, y in zip(a, b))


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--kokone", default=os.environ.get("KOKONE", "kokone"))
    a = ap.parse_args()
    failed = 0

    def check(ok, line):
        nonlocal failed
        print(("ok: " if ok else "FAILED: ") + line)
        failed += not ok

    with tempfile.TemporaryDirectory() as d:
        walk = ["--gait", "zmp", "--solver", "analytic", "--balance"]
        mj, verdict = in_mujoco(a.kokone, d, "walk", walk, [], 15.0)
        ticks = topic(mj, "/control/balance")
        imu = topic(mj, "/sensors/imu")
        closed = sum(t["mode"] == "closed_loop" for t in ticks)
        check(not verdict["fell"], f"the balanced dynamic walk in MuJoCo: {'fell at %.2f s' % verdict['fell_at_s'] if verdict['fell'] else 'stood'}, largest tilt {verdict['max_tilt_deg']:.1f}°")
        check(closed == len(ticks) > 300, f"closed loop on {closed} of {len(ticks)} ticks" + next((f" (fault: {t['fault']})" for t in ticks if t.get("fault")), ""))
        jitter = [l["message"] for l in topic(mj, "/log") if l["message"].startswith("streamed ")]
        print("the session over the pty: " + (jitter[0] if jitter else "no jitter line"))
        ages = sorted(r["age_s"] for r in imu)
        check(ages[-1] < 0.010, f"replies in {ages[len(ages) // 2] * 1e3:.2f} ms (median), {ages[-1] * 1e3:.2f} ms at most")
        sim = in_kokone_sim(a.kokone, d, "walk-sim", walk)
        a0, b0 = standing(mj), standing(sim)
        check(max(abs(x - y) for x, y in zip(a0, b0)) <= 2, f"still stance: MuJoCo counts {a0}, kokone-sim {b0}")
        tilt = ["--gait", "zmp", "--steps", "2", "--solver", "analytic", "--balance"]
        mj_t, _ = in_mujoco(a.kokone, d, "tilt", tilt, ["--slope-deg", "0,5"], 4.0)
        sim_t = in_kokone_sim(a.kokone, d, "tilt-sim", tilt + ["--sim-slope-deg", "0,5"])
        # The robot rolls onto the slope from the start: the roll rate rises by 2–3 counts a
        # reading, so one reading compares the two engines' clocks more than their physics (a
        # few milliseconds' difference in when the contacts settle is a count or two). The roll
        # channels (B, accelerometer y; D, gyro x) over the first 0.1 s are compared instead,
        # each kokone-sim reading against MuJoCo's nearest in time.
        a1, b1 = standing(mj_t), standing(sim_t)
        mj_r = readings(mj_t)
        roll = [max(abs(c[k] - min(mj_r, key=lambda r: abs(r[0] - t))[1][k]) for k in (1, 3))
                for t, c in readings(sim_t) if t <= 0.1]
        check(len(roll) >= 5 and med(roll) <= 1 and max(roll) <= 4,
              f"on a 5° sideways slope, the roll readings over the first 0.1 s: {med(roll)} counts apart (median), "
              f"{max(roll)} at most, over {len(roll)} readings; the first: MuJoCo {a1}, kokone-sim {b1}")
        stance = ["--targets", os.path.join(HERE, "..", "recordings", "targets", "stance-10s.json"),
                  "--solver", "analytic", "--balance"]
        mj_s, _ = in_mujoco(a.kokone, d, "stance", stance, ["--slope-deg", "0,5"], 12.0, command="run")
        sim_s = in_kokone_sim(a.kokone, d, "stance-sim", stance + ["--sim-slope-deg", "0,5"], command="run")
        a2, b2 = settled(mj_s, 3.0, 9.0), settled(sim_s, 3.0, 9.0)
        check(gap(a2, b2) <= 2, f"the stance settled on a 5° sideways slope (median, 3–9 s): MuJoCo counts {a2}, kokone-sim {b2}")
        open_walk = ["--gait", "zmp", "--solver", "analytic"]
        emu = os.path.join(d, "open-emulator.mcap")
        subprocess.run([a.kokone, "walk", *open_walk, "--out", emu], capture_output=True, check=True)
        lock = json.loads(subprocess.run([sys.executable, os.path.join(HERE, "mujoco_ssc32.py"), "--kokone", a.kokone,
                                          "--replay", emu, "--duration-s", "13"], capture_output=True, check=True, text=True).stdout)
        sim_o = in_kokone_sim(a.kokone, d, "open-sim", open_walk)
        sim_v = topic(sim_o, "/sim/verdict")[0]
        sim_tilt = sim_v["max_tilt_rad"] * 57.29577951308232
        check(not lock["fell"] and not sim_v["fell"] and abs(lock["max_tilt_deg"] - sim_tilt) <= 2.0,
              f"the open-loop dynamic walk's bytes lock-step into the MuJoCo board: {'fell at %.2f s' % lock['fell_at_s'] if lock['fell'] else 'stood'}, "
              f"largest tilt {lock['max_tilt_deg']:.1f}°; kokone-sim {'fell' if sim_v['fell'] else 'stood'}, {sim_tilt:.1f}°")
        # The fall, lock-step: kokone-sim's session (its gains 0, so that its bytes are the plan's
        # whatever its sensors read) fed at its times to the MuJoCo board, whose answers to the
        # same queries at the same physics times are compared with kokone-sim's, count by count.
        zero = os.path.join(d, "zero-gains.json")
        with open(zero, "w") as f:
            json.dump({"rate_gain_s": [0, 0], "lean_gain_per_s": [0, 0]}, f)
        fall = [*stance, "--balance-params", zero, "--sim-pitch-deg", "20"]
        ours = {}
        for step in ("0.001", "0.005"):
            ours[step] = in_kokone_sim(a.kokone, d, "fall-" + step, fall + ["--sim-step-s", step], command="run")
        mj_fall = json.loads(subprocess.run([sys.executable, os.path.join(HERE, "mujoco_ssc32.py"), "--kokone", a.kokone,
                                             "--replay", ours["0.001"], "--replies", "--initial-pitch-deg", "20", "--duration-s", "1"],
                                            capture_output=True, check=True, text=True).stdout)
        theirs = [b for _, b in mj_fall.get("replies", []) if len(b) == 5]
        fell_s = topic(ours["0.001"], "/sim/verdict")[0]["fell_at_s"]
        for step, path in ours.items():
            with open(path, "rb") as f:
                rx = [(m.log_time / 1e9, json.loads(m.data)["bytes"])
                      for _, _, m in make_reader(f).iter_messages(topics=["/ssc32/rx"])]
            # The first answer is the first read's invalid one (all 0 in both); then readings.
            pairs = [(t, b, c) for (t, b), c in zip([r for r in rx if len(r[1]) == 5], theirs)][1:]
            falling = [gap(b, c) for t, b, c in pairs if t <= fell_s]
            if not falling:
                check(False, f"a fall at {step} s steps: no readings before the tilt passed 45° to compare")
                continue
            t0, b0, c0 = pairs[0]
            line = (f"a fall (20° forward about the soles' front edge; kokone-sim at {float(step) * 1e3:.0f} ms steps, "
                    f"MuJoCo lock-step on its bytes): the first reading, {t0 * 1e3:.0f} ms in, MuJoCo {c0}, kokone-sim {b0}; "
                    f"the {len(falling)} readings until the tilt passes 45° ({fell_s:.2f} s) {med(falling)} apart (median), "
                    f"{max(falling)} at most")
            if step == "0.001":
                check(gap(b0, c0) <= 2, line)
            else:
                print(line)
    sys.exit(1 if failed else 0)


if __name__ == "__main__":
    main()
