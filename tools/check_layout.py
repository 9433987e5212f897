#!/usr/bin/env python3
"""Checks the shipped Foxglove layout (tools/foxglove-layout.json) against what Kokone records:

- every panel the layout tree names (tabs included) is configured, and every configured panel
  is placed;
- every message path of a Plot or Raw Messages panel (`/topic.field[index]…`) names a topic that
  one of the given recordings has, and its fields resolve in the JSON schema that recording
  stores for the channel (read by the Python `mcap` package), fixed-size arrays within bounds;
- every topic of the 3D panel is recorded;
- a Teleop panel publishes on the topic `kokone walk --teleop` takes, often enough for its
  watchdog, each button a Twist field.

    python3 tools/check_layout.py tools/foxglove-layout.json RECORDING.mcap...

Exit 0 when all of it holds, 1 otherwise.
"""

import json
import re
import sys

from mcap.reader import make_reader

TELEOP_TOPIC = "/teleop/cmd_vel"
WATCHDOG_S = 0.3
TWIST_FIELDS = {"linear-x", "linear-y", "linear-z", "angular-x", "angular-y", "angular-z"}

TOKEN = re.compile(r"\.(\w+)|\[(\d+|:)\]|\{[^}]*\}")


def fail(message: str) -> int:
    print(f"check_layout: {message}", file=sys.stderr)
    return 1


def deref(schema: dict, root: dict) -> dict:
    while "$ref" in schema:
        ref = schema["$ref"]
        if not ref.startswith("#/"):
            raise ValueError(f"cannot follow $ref {ref}")
        at = root
        for part in ref[2:].split("/"):
            at = at[part]
        schema = at
    return schema


def alternatives(schema: dict, root: dict) -> list:
    """The object or array forms a schema allows (`Option`s are anyOf/oneOf with null)."""
    schema = deref(schema, root)
    for key in ("anyOf", "oneOf", "allOf"):
        if key in schema:
            out = []
            for s in schema[key]:
                out.extend(alternatives(s, root))
            return out
    return [schema]


def resolve(schema: dict, root: dict, rest: str, path: str) -> str | None:
    """None when `rest` (the path after the topic) resolves in `schema`, else why not."""
    pos = 0
    current = [schema]
    while pos < len(rest):
        m = TOKEN.match(rest, pos)
        if not m:
            return f"{path}: cannot parse {rest[pos:]!r}"
        pos = m.end()
        field, index = m.group(1), m.group(2)
        if m.group(0).startswith("{"):
            continue  # a filter keeps the element's type
        nxt = []
        for s in current:
            for alt in alternatives(s, root):
                if field is not None and field in alt.get("properties", {}):
                    nxt.append(alt["properties"][field])
                if index is not None and alt.get("type") == "array" and "items" in alt:
                    if index != ":" and "maxItems" in alt and int(index) >= alt["maxItems"]:
                        return f"{path}: index {index} past the {alt['maxItems']} items of the array"
                    nxt.append(alt["items"])
        if not nxt:
            what = f"field {field!r}" if field is not None else f"index [{index}]"
            return f"{path}: the schema has no {what} there"
        current = nxt
    return None


def main() -> int:
    layout_path, recordings = sys.argv[1], sys.argv[2:]
    layout = json.load(open(layout_path))
    config = layout["configById"]
    schemas = {}  # topic -> JSON schema
    for recording in recordings:
        with open(recording, "rb") as f:
            summary = make_reader(f).get_summary()
        for channel in summary.channels.values():
            schema = summary.schemas.get(channel.schema_id)
            if schema is not None and schema.encoding == "jsonschema":
                schemas.setdefault(channel.topic, json.loads(schema.data))

    placed = set()

    def walk(node):
        if isinstance(node, str):
            placed.add(node)
            if node.startswith("Tab!"):
                for tab in config.get(node, {}).get("tabs", []):
                    if "layout" in tab:
                        walk(tab["layout"])
        elif isinstance(node, dict):
            walk(node["first"])
            walk(node["second"])

    walk(layout["layout"])
    if missing := sorted(placed - set(config)):
        return fail(f"the layout places {', '.join(missing)}, which have no configuration")
    if unplaced := sorted(set(config) - placed):
        return fail(f"{', '.join(unplaced)} configured but placed nowhere")

    paths = 0
    for panel, cfg in config.items():
        values = [p["value"] for p in cfg.get("paths", [])]
        if panel.startswith("RawMessages!"):
            values.append(cfg["topicPath"])
        for value in values:
            topic, _, rest = value.partition(".")
            rest = "." + rest if rest else ""
            if topic not in schemas:
                return fail(f"{panel}: {value}: no recording given has the topic {topic}")
            if why := resolve(schemas[topic], schemas[topic], rest, f"{panel}: {value}"):
                return fail(why)
            paths += 1
        if "topicToRender" in cfg and cfg["topicToRender"] not in schemas:
            return fail(f"{panel}: shows {cfg['topicToRender']}, which no recording given has")
        for topic in cfg.get("topics", {}):
            if topic not in schemas:
                return fail(f"{panel}: the 3D panel shows {topic}, which no recording given has")
        if panel.startswith("Teleop!"):
            # The topic `kokone walk --teleop` takes a client's Twist on, often enough for
            # its watchdog (--command-timeout-s, 0.3 s by default) not to stop a held button.
            if cfg.get("topic") != TELEOP_TOPIC:
                return fail(f"{panel}: publishes on {cfg.get('topic')!r}; kokone takes steering on {TELEOP_TOPIC}")
            if not 1.0 / cfg.get("publishRate", 1) < WATCHDOG_S:
                return fail(f"{panel}: {cfg.get('publishRate', 1)} Hz leaves more than kokone's {WATCHDOG_S} s watchdog between messages")
            for button in ("upButton", "downButton", "leftButton", "rightButton"):
                b = cfg.get(button, {})
                if b.get("field") not in TWIST_FIELDS or not isinstance(b.get("value"), (int, float)):
                    return fail(f"{panel}: {button} {b} is not a Twist field and a number")
    print(f"foxglove layout: {len(config)} panels placed, {paths} message paths resolve in the recordings' schemas (mcap)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
