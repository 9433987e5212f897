#!/usr/bin/env python3
"""`kokone tune` (CMA-ES, the cmaes crate) beside Optuna (tools/optuna_tune.py, TPE and CMA-ES) at
the same budget: the same search space, the same seeded worlds, the same number of trials, both
on every core (kokone tune's own pool; two Optuna workers on one SQLite study).

For each seed, each route's study is run and its best trial read: objective, worlds stood, speed
achieved, and the trial at which the best was found. Prints a Markdown table.

Optuna's CMA-ES sampler needs the `cmaes` package (`pip install cmaes==0.12.0`).

Usage: tune_vs_optuna.py [--kokone target/release/kokone] [--budget 80] [--worlds 10]
                         [--seeds 1,2] [--routes tune,tpe,cmaes] [--workers 2]
"""

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time

import optuna
from mcap.reader import make_reader

HERE = os.path.dirname(os.path.abspath(__file__))


def kokone_tune(kokone, budget, worlds, seed, tmp):
    out = os.path.join(tmp, f"study-{seed}.mcap")
    start = time.perf_counter()
    run = subprocess.run([kokone, "tune", "--budget", str(budget), "--worlds", str(worlds), "--seed", str(seed),
                          "--out", out], capture_output=True, text=True)
    wall = time.perf_counter() - start
    if run.returncode != 0:
        sys.exit(f"tune_vs_optuna: kokone tune failed: {run.stderr.strip()}")
    # The study's last /tune/best: the best trial and its score.
    with open(out, "rb") as f:
        best = [json.loads(m.data) for _, _, m in make_reader(f).iter_messages(topics=["/tune/best"])]
    if not best:
        sys.exit(f"tune_vs_optuna: {out} has no /tune/best")
    score = best[-1]["score"]
    return {"objective": score["objective"], "stood": score["stood"], "speed_m_s": score["speed_m_s"],
            "found_at": best[-1]["trial"], "wall_s": wall}


def optuna_route(kokone, sampler, budget, worlds, seed, workers, tmp):
    storage = f"sqlite:///{os.path.join(tmp, f'{sampler}-{seed}.db')}"
    name = f"{sampler}-{seed}"
    optuna.create_study(study_name=name, storage=storage, direction="maximize")
    cmd = [sys.executable, os.path.join(HERE, "optuna_tune.py"), "--kokone", kokone, "--storage", storage,
           "--study", name, "--trials", str(budget), "--worlds", str(worlds), "--seed", str(seed),
           "--sampler", sampler]
    start = time.perf_counter()
    procs = [subprocess.Popen(cmd + ["--worker", str(k)], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
             for k in range(workers)]
    for p in procs:
        _, err = p.communicate()
        if p.returncode != 0:
            sys.exit(f"tune_vs_optuna: optuna_tune failed: {err.strip()}")
    wall = time.perf_counter() - start
    study = optuna.load_study(study_name=name, storage=storage)
    done = [t for t in study.trials if t.state == optuna.trial.TrialState.COMPLETE]
    # The budget: the first `budget` trials (workers that asked at once may have added one more).
    done = sorted(done, key=lambda t: t.number)[:budget]
    best = max(done, key=lambda t: t.value)
    return {"objective": best.value, "stood": best.user_attrs.get("stood"), "speed_m_s": best.user_attrs.get("speed_m_s"),
            "found_at": best.number, "wall_s": wall, "trials": len(done)}


def main():
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--kokone", default="target/release/kokone")
    p.add_argument("--budget", type=int, default=80)
    p.add_argument("--worlds", type=int, default=10)
    p.add_argument("--seeds", default="1,2")
    p.add_argument("--routes", default="tune,tpe,cmaes")
    p.add_argument("--workers", type=int, default=2)
    a = p.parse_args()
    if not os.access(a.kokone, os.X_OK):
        sys.exit(f"tune_vs_optuna: {a.kokone} is not an executable kokone (build it: cargo build --release)")
    if a.budget < 1 or a.worlds < 1:
        sys.exit("tune_vs_optuna: --budget and --worlds must be at least 1")
    optuna.logging.set_verbosity(optuna.logging.WARNING)
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        for seed in [int(s) for s in a.seeds.split(",")]:
            for route in a.routes.split(","):
                if route == "tune":
                    r = kokone_tune(a.kokone, a.budget, a.worlds, seed, tmp)
                    what = "kokone tune (CMA-ES, cmaes crate)"
                else:
                    r = optuna_route(a.kokone, route, a.budget, a.worlds, seed, a.workers, tmp)
                    what = f"Optuna {route.upper() if route == 'tpe' else 'CMA-ES'}, {a.workers} workers"
                rows.append((seed, what, r))
                print(f"seed {seed}, {what}: {json.dumps(r)}", file=sys.stderr)
    print(f"{a.budget} trials of {a.worlds} worlds each")
    print()
    print("| seed | route | best objective | stood | speed achieved | found at trial | wall |")
    print("|---:|---|---:|---:|---:|---:|---:|")
    for seed, what, r in rows:
        print(f"| {seed} | {what} | {r['objective']:.4f} | {r['stood']} of {a.worlds} | {r['speed_m_s']:.3f} m/s | "
              f"{r['found_at']} | {r['wall_s']:.0f} s |")


if __name__ == "__main__":
    main()
