#!/usr/bin/env python3
"""Writes the Foxglove-typed messages (/tf, /scene, /joint_states, /log) of a recording as JSON
lines, for check.mjs. Uses the `mcap` PyPI package.

    python3 tools/foxglove/extract.py RECORDING.mcap OUT.jsonl
"""

import json
import sys

from mcap.reader import make_reader

with open(sys.argv[1], "rb") as f, open(sys.argv[2], "w") as out:
    for schema, channel, message in make_reader(f).iter_messages(topics=["/tf", "/scene", "/joint_states", "/log"]):
        out.write(json.dumps({"topic": channel.topic, "schema": schema.name, "message": json.loads(message.data)}) + "\n")
