#!/usr/bin/env python3
"""Writes MCAP files with the Python `mcap` package's own writer (not Kokone's), for
`kokone check` and `kokone inspect` to read: valid files of another writer are valid.

    python3 tools/foreign_mcap.py OUT_DIR

writes OUT_DIR/python-lz4.mcap (lz4 chunks), OUT_DIR/python-zstd.mcap (zstd chunks) and
OUT_DIR/python-plain.mcap (uncompressed chunks): a JSON-schema'd JSON channel, a /log channel
with Foxglove's Log schema, an attachment and a metadata record. Deterministic (fixed times).
"""
import json
import sys
from pathlib import Path

from mcap.writer import CompressionType, Writer

LOG_SCHEMA = {
    "title": "foxglove.Log",
    "type": "object",
    "properties": {
        "timestamp": {"type": "object", "properties": {"sec": {"type": "integer"}, "nsec": {"type": "integer"}}},
        "level": {"type": "integer"},
        "message": {"type": "string"},
        "name": {"type": "string"},
        "file": {"type": "string"},
        "line": {"type": "integer"},
    },
}
POINT_SCHEMA = {
    "type": "object",
    "properties": {"x_m": {"type": "number"}, "y_m": {"type": "number"}},
    "required": ["x_m", "y_m"],
}


def write(path: Path, compression: CompressionType) -> None:
    with open(path, "wb") as f:
        w = Writer(f, compression=compression, chunk_size=4096)
        w.start(profile="", library="python mcap 1.6.0 (tools/foreign_mcap.py)")
        point = w.register_schema("example.Point", "jsonschema", json.dumps(POINT_SCHEMA).encode())
        log = w.register_schema("foxglove.Log", "jsonschema", json.dumps(LOG_SCHEMA).encode())
        points = w.register_channel("/example/point", "json", point)
        logs = w.register_channel("/log", "json", log)
        for i in range(500):
            t = 1_000_000_000 + i * 10_000_000
            w.add_message(points, t, json.dumps({"x_m": i * 0.01, "y_m": -i * 0.02}).encode(), t, sequence=i)
            if i % 50 == 0:
                line = {"timestamp": {"sec": t // 10**9, "nsec": t % 10**9}, "level": 2,
                        "message": f"step {i}", "name": "foreign", "file": "", "line": 0}
                w.add_message(logs, t, json.dumps(line).encode(), t, sequence=i // 50)
        w.add_attachment(1_000_000_000, 1_000_000_000, "notes.txt", "text/plain", b"written by Python")
        w.add_metadata("session", {"writer": "python mcap"})
        w.finish()


def main() -> None:
    out = Path(sys.argv[1])
    out.mkdir(parents=True, exist_ok=True)
    write(out / "python-lz4.mcap", CompressionType.LZ4)
    write(out / "python-zstd.mcap", CompressionType.ZSTD)
    write(out / "python-plain.mcap", CompressionType.NONE)


if __name__ == "__main__":
    main()
