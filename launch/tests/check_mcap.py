#!/usr/bin/env python3
"""Read an hrc recording with the official `mcap` package (PyPI), independently of our reader.

Prints, per channel: schema name and encoding, message encoding, and the message count, both
from the summary's statistics and by iterating every message (they must agree). Every JSON
message must parse. Used by launch/tests/pipeline.rs; `.ci/run` installs `mcap`.
"""
import json
import sys

from mcap.reader import make_reader


def main(path):
    with open(path, "rb") as f:
        reader = make_reader(f)
        summary = reader.get_summary()
        if summary is None or summary.statistics is None:
            raise SystemExit(f"{path}: no summary / statistics")
        stats = summary.statistics.channel_message_counts
        channels = {}
        for cid, ch in summary.channels.items():
            schema = summary.schemas[ch.schema_id]
            channels[ch.topic] = {
                "schema": schema.name,
                "schema_encoding": schema.encoding,
                "encoding": ch.message_encoding,
                "count": int(stats.get(cid, 0)),
                "iterated": 0,
            }
        for _schema, channel, message in reader.iter_messages():
            channels[channel.topic]["iterated"] += 1
            if channel.message_encoding == "json":
                json.loads(message.data)
        meta = {}
        for m in reader.iter_metadata():
            meta[m.name] = dict(m.metadata)
    for topic, c in channels.items():
        if c["count"] != c["iterated"]:
            raise SystemExit(f"{topic}: statistics say {c['count']}, iterated {c['iterated']}")
    print(json.dumps({"channels": channels, "metadata": meta}))


if __name__ == "__main__":
    main(sys.argv[1])
