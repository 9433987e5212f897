#!/usr/bin/env python3
"""Measures how punctually a streamed session sends its frames, from the recording alone, with
the `mcap` PyPI package: every frame's due time is its /ssc32/command log time, its send time
the log time of the /ssc32/tx write that carried it (the port clock when the write returned:
Kokone's own figure, on /log, is taken just before the write). Optionally keeps one core
busy with another process while the session runs.

    python3 tools/stream_jitter.py KOKONE_BINARY [--load] [--runs N] [-- extra walk args]

Runs `kokone walk --gait zmp --solver analytic --pty-emulator` (30 steps at 5 cm/s, a frame every
20 ms, 50 Hz) and prints, per run and over all runs, the median, p99 and largest lateness and
the frames later than 1 ms; compares with the session's own /log line.
"""

import argparse
import json
import multiprocessing
import os
import subprocess
import sys
import tempfile

from mcap.reader import make_reader


def busy() -> None:
    while True:
        pass


def lateness(path: str):
    due, sent, log = [], [], []
    with open(path, "rb") as f:
        for _, channel, message in make_reader(f).iter_messages(log_time_order=False):
            if channel.topic == "/ssc32/command":
                due.append(message.log_time)
            elif channel.topic == "/ssc32/tx":
                text = json.loads(message.data)["text"]
                if text.startswith("#"):
                    sent.append(message.log_time)
            elif channel.topic == "/log":
                log.append(json.loads(message.data)["message"])
    if len(due) != len(sent):
        sys.exit(f"{path}: {len(due)} frames encoded but {len(sent)} written")
    # The start frame and the first pose's frame wait for the board (the start frame has no move
    # time: the session asks the board until it is done); the streamed ticks follow.
    late_ms = [(s - d) / 1e6 for d, s in zip(due[2:], sent[2:])]
    return late_ms, [line for line in log if line.startswith("streamed")]


def quantile(values, q):
    v = sorted(values)
    return v[min(len(v) - 1, int(q * len(v)))]


def describe(late_ms):
    n = len(late_ms)
    over = sum(1 for x in late_ms if x > 1.0)
    return (
        f"{n} frames: median {quantile(late_ms, 0.5):.3f} ms, p99 {quantile(late_ms, 0.99):.3f} ms, "
        f"max {max(late_ms):.3f} ms, {over} later than 1 ms"
    )


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("kokone")
    parser.add_argument("--load", action="store_true", help="keep one core busy meanwhile")
    parser.add_argument("--runs", type=int, default=1)
    parser.add_argument("extra", nargs="*")
    args = parser.parse_args()
    hog = None
    if args.load:
        hog = multiprocessing.Process(target=busy, daemon=True)
        hog.start()
    everything = []
    try:
        with tempfile.TemporaryDirectory() as scratch:
            for run in range(args.runs):
                out = os.path.join(scratch, f"run{run}.mcap")
                cmd = [args.kokone, "walk", "--gait", "zmp", "--solver", "analytic", "--pty-emulator", "--out", out]
                subprocess.run(cmd + args.extra, check=True, stdout=subprocess.DEVNULL)
                late_ms, own = lateness(out)
                everything += late_ms
                print(f"run {run + 1}: {describe(late_ms)}; kokone says: {'; '.join(own)}")
    finally:
        if hog is not None:
            hog.terminate()
    load = "one core kept busy" if args.load else "idle"
    print(f"all runs ({load}, {os.cpu_count()} cores): {describe(everything)}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
