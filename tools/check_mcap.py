#!/usr/bin/env python3
"""Opens a Kokone recording with an independent MCAP reader (the `mcap` PyPI package) and
checks its channel list, schemas, encodings and message counts.

    python3 tools/check_mcap.py RECORDING.mcap --poses 25 [--ga]

Exit 0 if everything matches, 1 with one line per problem otherwise.
"""

import argparse
import json
import sys

from mcap.reader import make_reader

CHANNELS = {
    "/robot/description": "kokone.RobotDescription",
    "/ssc32/calibration": "kokone.Calibration",
    "/plan/params": "kokone.PlanParams",
    "/plan/targets": "kokone.PlanTarget",
    "/ik/ga/generation": "kokone.GaGeneration",
    "/ik/solution": "kokone.IkSolution",
    "/ssc32/command": "kokone.Ssc32Command",
    "/ssc32/tx": "kokone.SerialBytes",
    "/ssc32/rx": "kokone.SerialBytes",
    "/tf": "foxglove.FrameTransforms",
    "/scene": "foxglove.SceneUpdate",
    "/joint_states": "foxglove.JointStates",
    "/log": "foxglove.Log",
    "/replay/frame": "kokone.ReplayFrame",
}


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("recording")
    parser.add_argument("--poses", type=int, required=True, help="poses the session completed")
    parser.add_argument("--ga", action="store_true", help="the session used the GA solver")
    args = parser.parse_args()

    problems = []
    with open(args.recording, "rb") as f:
        reader = make_reader(f)
        summary = reader.get_summary()
        if summary is None:
            print(f"{args.recording}: no summary section (an unfinished recording?)")
            return 1
        channels = {c.topic: c for c in summary.channels.values()}
        if set(channels) != set(CHANNELS):
            problems.append(f"channels {sorted(channels)} != {sorted(CHANNELS)}")
        for topic, schema_name in CHANNELS.items():
            channel = channels.get(topic)
            if channel is None:
                continue
            schema = summary.schemas[channel.schema_id]
            if schema.name != schema_name or schema.encoding != "jsonschema" or channel.message_encoding != "json":
                problems.append(f"{topic}: schema {schema.name}/{schema.encoding}, encoding {channel.message_encoding}")
            json.loads(schema.data)  # the schema is JSON
        counts = {topic: 0 for topic in CHANNELS}
        last_time = {}
        ease_steps = 1
        for schema, channel, message in reader.iter_messages(log_time_order=False):
            counts[channel.topic] += 1
            payload = json.loads(message.data)
            if channel.topic == "/plan/params":
                ease_steps = payload.get("ease_steps", 1)
            if message.log_time < last_time.get(channel.topic, 0):
                problems.append(f"{channel.topic}: log time goes back at sequence {message.sequence}")
            last_time[channel.topic] = message.log_time
        stats = summary.statistics
        if stats is not None and stats.message_count != sum(counts.values()):
            problems.append(f"statistics say {stats.message_count} messages, read {sum(counts.values())}")
        metadata = [m.name for m in reader.iter_metadata()]
        if "kokone.session" not in metadata:
            problems.append(f"no kokone.session metadata (found {metadata})")

    n = args.poses
    expected = {
        "/robot/description": 1,
        "/ssc32/calibration": 1,
        "/plan/params": 1,
        "/plan/targets": n,
        "/ik/solution": 2 * n,
        # The start frame (the neutral stance, no move time), then each pose's eased moves.
        "/ssc32/command": 1 + ease_steps * n,
        "/tf": n,
        "/scene": n,
        "/joint_states": n,
    }
    for topic, want in expected.items():
        if counts[topic] != want:
            problems.append(f"{topic}: {counts[topic]} messages, expected {want}")
    if counts["/ssc32/tx"] < n:
        problems.append(f"/ssc32/tx: {counts['/ssc32/tx']} messages, expected at least {n}")
    if args.ga and counts["/ik/ga/generation"] < 2 * n:
        problems.append(f"/ik/ga/generation: {counts['/ik/ga/generation']} messages, expected at least {2 * n}")
    if counts["/log"] < 1:
        problems.append("/log: no message")

    for p in problems:
        print(f"{args.recording}: {p}")
    if not problems:
        total = sum(counts.values())
        print(f"{args.recording}: ok, {total} messages on {len(channels)} channels (mcap {__import__('mcap').__version__})")
    return 1 if problems else 0


if __name__ == "__main__":
    sys.exit(main())
