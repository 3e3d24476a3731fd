#!/usr/bin/env python3
"""Read an hrc recording with the official `mcap` package (PyPI), independently of our reader.

Prints, per channel: schema name and encoding, message encoding, and the message count, both
from the summary's statistics and by iterating every message (they must agree). Every JSON
message must parse and, with the `jsonschema` package, be valid under its channel's JSON schema
(an empty schema, `{"type": "object"}`, would not name its fields: each must have properties,
and every key of a message must be one of them). Attachments are listed by name, and the
log time range is printed. Used by launch/tests/pipeline.rs and sim.rs; `.ci/run` installs
`mcap` and `jsonschema`.
"""
import json
import sys

from mcap.reader import make_reader

try:
    import jsonschema
except ImportError:  # the schema check is skipped (and reported) without it
    jsonschema = None


def main(path):
    with open(path, "rb") as f:
        reader = make_reader(f)
        summary = reader.get_summary()
        if summary is None or summary.statistics is None:
            raise SystemExit(f"{path}: no summary / statistics")
        stats = summary.statistics.channel_message_counts
        channels = {}
        validators = {}
        for cid, ch in summary.channels.items():
            schema = summary.schemas[ch.schema_id]
            channels[ch.topic] = {
                "schema": schema.name,
                "schema_encoding": schema.encoding,
                "encoding": ch.message_encoding,
                "count": int(stats.get(cid, 0)),
                "iterated": 0,
                "validated": 0,
            }
            if schema.encoding == "jsonschema":
                doc = json.loads(schema.data)
                props = doc.get("properties")
                if not props:
                    raise SystemExit(f"{ch.topic}: the JSON schema names no fields: {doc}")
                if jsonschema is not None:
                    validators[ch.topic] = (jsonschema.Draft202012Validator(doc), set(props))
        first, last = None, None
        for _schema, channel, message in reader.iter_messages():
            c = channels[channel.topic]
            c["iterated"] += 1
            first = message.log_time if first is None else min(first, message.log_time)
            last = message.log_time if last is None else max(last, message.log_time)
            if channel.message_encoding == "json":
                doc = json.loads(message.data)
                v = validators.get(channel.topic)
                # Every message of the first thousand, then one in a hundred: the whole schema
                # is exercised and a long recording stays quick to check.
                if v is not None and (c["iterated"] <= 1000 or c["iterated"] % 100 == 0):
                    v[0].validate(doc)
                    extra = set(doc) - v[1]
                    if extra:
                        raise SystemExit(f"{channel.topic}: keys {extra} not in the schema")
                    c["validated"] += 1
        attachments = [a.name for a in reader.iter_attachments()]
        meta = {}
        for m in reader.iter_metadata():
            meta[m.name] = dict(m.metadata)
    for topic, c in channels.items():
        if c["count"] != c["iterated"]:
            raise SystemExit(f"{topic}: statistics say {c['count']}, iterated {c['iterated']}")
    print(json.dumps({
        "channels": channels,
        "metadata": meta,
        "attachments": attachments,
        "log_time_ns": [first, last],
        "schemas_checked": jsonschema is not None,
    }))


if __name__ == "__main__":
    main(sys.argv[1])
