#!/usr/bin/env python3
"""What fells a candidate walk in its random worlds: each condition taken out in turn.

`kokone trial` walks a candidate in seeded random worlds and says which fall; this says why.
For every world that falls it walks the world again (`kokone walk --gait zmp --solver analytic
--sim`, the flags the trial prints for it) once with each condition put back to nominal — the
servos' stiffness, the mass, the trunk's centre-of-mass offset, the friction, the slope, the
push, the joint zero offsets, the sensor delay — and reports those whose removal makes the world
stand. A condition listed alone fells the world by itself (given the rest); a world with none
falls from the sum of them.

    python3 tools/world_ablation.py --kokone target/release/kokone PARAMS.json \
        --worlds 20 --seed 99 [--ranges FILE] [--markdown]

The walks are deterministic (virtual clock, seeded draws), so the same command gives the same
table. Run from tools/test.sh on two worlds.
"""

import argparse
import concurrent.futures as cf
import json
import os
import shlex
import subprocess
import sys

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import robustness  # noqa: E402  (its `run`: one `kokone walk --sim`, its verdict)

# Each world flag, by the name of its condition, and the value that puts it back to nominal
# (None: the flag is dropped).
CONDITIONS = {
    "--servo-full-torque-error-deg": "servo stiffness",
    "--mass-scale": "mass",
    "--sim-com-offset-mm": "centre-of-mass offset",
    "--friction": "friction",
    "--sim-slope-deg": "slope",
    "--sim-push": "push",
    "--sim-joint-offsets-deg": "joint offsets",
    "--sim-sensor-delay-s": "sensor delay",
}


def parse_flags(flags):
    words = shlex.split(flags)
    if len(words) % 2:
        raise SystemExit(f"world_ablation: cannot read the trial's flags {flags!r}; is `kokone` this tool's version?")
    return dict(zip(words[0::2], words[1::2]))


def walk(kokone, candidate, has_balance, flags):
    """The world's walk with these flags: (fell, fell_at_s, why it stopped). A session the guard
    stopped before its end (a frame beyond a servo's range or rated speed, the balance stage's
    corrections added) does not stand, as in `kokone trial`: (True, None, the reason)."""
    args = ["--gait", "zmp", "--solver", "analytic", "--params", candidate] + (["--balance"] if has_balance else [])
    for k, v in flags.items():
        args += [k, v]
    r = robustness.run(kokone, args)
    if "error" in r:
        if "error: stopped;" in r["error"]:
            return True, None, r["error"].split("holds everything recorded before: ", 1)[-1].strip()
        raise SystemExit(f"world_ablation: `kokone walk {shlex.join(args)} --sim` gave no verdict: {r['error']}")
    return r["fell"], r["fell_at_s"], None


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--kokone", default=os.environ.get("KOKONE", "kokone"))
    ap.add_argument("candidate", metavar="PARAMS.json")
    ap.add_argument("--worlds", type=int, default=10)
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--ranges", help="the worlds' ranges (as `kokone trial --ranges`)")
    ap.add_argument("--jobs", type=int, default=os.cpu_count() or 1)
    ap.add_argument("--markdown", action="store_true")
    a = ap.parse_args()

    try:
        with open(a.candidate) as f:
            has_balance = json.load(f).get("balance") is not None
    except (OSError, ValueError) as e:
        raise SystemExit(f"world_ablation: cannot read the candidate {a.candidate}: {e}")
    cmd = [a.kokone, "trial", a.candidate, "--worlds", str(a.worlds), "--seed", str(a.seed)]
    if a.ranges:
        cmd += ["--ranges", a.ranges]
    try:
        p = subprocess.run(cmd, capture_output=True, text=True)
    except OSError as e:
        raise SystemExit(f"world_ablation: cannot run {a.kokone}: {e}; give the kokone binary with --kokone")
    if p.returncode != 0:
        raise SystemExit(f"world_ablation: `{shlex.join(cmd)}` failed: {p.stderr.strip()}")
    trial = json.loads(p.stdout)
    if trial["score"].get("refused"):
        raise SystemExit(f"world_ablation: the planner refuses the candidate {a.candidate}: {trial['score']['refused']}")

    fallen = [w for w in trial["worlds"] if not w["stood"]]
    jobs = []
    for w in fallen:
        flags = parse_flags(w["flags"])
        jobs.append((w, None, flags))
        for k in flags:
            if k in CONDITIONS:
                jobs.append((w, k, {f: v for f, v in flags.items() if f != k}))
    with cf.ThreadPoolExecutor(max(1, a.jobs)) as ex:
        results = list(ex.map(lambda j: walk(a.kokone, a.candidate, has_balance, j[2]), jobs))

    rows = []
    by_world = {}
    for (w, k, _), r in zip(jobs, results):
        by_world.setdefault(w["world"]["index"], (w, {}))[1][k] = r
    counts = {name: 0 for name in CONDITIONS.values()}
    unexplained = 0
    for index, (w, res) in sorted(by_world.items()):
        fell, at, stopped = res[None]
        if not fell:
            raise SystemExit(f"world_ablation: world {index} fell in the trial but stands walked again; the walk is not the trial's")
        saved = [CONDITIONS[k] for k, (f, _, _) in res.items() if k is not None and not f]
        for s in saved:
            counts[s] += 1
        unexplained += not saved
        world = w["world"]
        push = world.get("push")
        push_text = (
            f"{(push['force_n'][0] ** 2 + push['force_n'][1] ** 2) ** 0.5 * push['duration_s']:.3f} N·s at {push['at_s']:.2f} s"
            if push
            else "none"
        )
        when = f"stopped ({stopped})" if stopped else f"{at:.2f} s"
        rows.append((index, when, push_text, ", ".join(saved) or "none alone (their sum)"))

    stood = trial["score"]["stood"]
    if a.markdown:
        print(f"{stood} of {len(trial['worlds'])} worlds stand (seed {a.seed}); the falls, and what stands each if taken out:\n")
        print("| world | falls at | push | stands without |")
        print("|---:|---:|---|---|")
        for index, at, push_text, saved in rows:
            print(f"| {index} | {at} | {push_text} | {saved} |")
        print()
        print("| condition | falls it saves |")
        print("|---|---:|")
        for name, n in counts.items():
            print(f"| {name} | {n} of {len(rows)} |")
        print(f"| none alone | {unexplained} of {len(rows)} |")
    else:
        print(f"{stood} of {len(trial['worlds'])} worlds stand (seed {a.seed})")
        for index, at, push_text, saved in rows:
            print(f"world {index}: falls at {at} (push {push_text}); stands without: {saved}")
        print("falls saved by taking out: " + ", ".join(f"{n} {c}" for c, n in counts.items()) + f"; none alone: {unexplained}")


if __name__ == "__main__":
    try:
        sys.exit(main())
    except BrokenPipeError:
        # A reader that closed early (`| head`): nothing more to say.
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        sys.exit(1)
