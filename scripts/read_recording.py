#!/usr/bin/env python3
"""Reads a robrl recording with the independent Python `mcap` reader (not robrl's own).

Checks that the file has a summary, that every channel has a JSON Schema, and that every
message parses as JSON; prints the messages per channel. Exit status 1 (one line on stderr)
when a check fails.

    python3 scripts/read_recording.py FILE.mcap
"""

import collections
import json
import sys

from mcap.reader import make_reader


def main(path: str) -> int:
    with open(path, "rb") as f:
        reader = make_reader(f)
        summary = reader.get_summary()
        if summary is None:
            print(f"{path}: no summary section", file=sys.stderr)
            return 1
        for channel in summary.channels.values():
            schema = summary.schemas.get(channel.schema_id)
            if schema is None or schema.encoding != "jsonschema" or not schema.data:
                print(f"{path}: channel {channel.topic} has no JSON Schema", file=sys.stderr)
                return 1
            json.loads(schema.data)
        counts = collections.Counter()
        for _schema, channel, message in reader.iter_messages():
            json.loads(message.data)
            counts[channel.topic] += 1
    total = sum(counts.values())
    if total != summary.statistics.message_count:
        print(f"{path}: read {total} messages, the statistics say {summary.statistics.message_count}", file=sys.stderr)
        return 1
    print(f"{path}: {len(summary.channels)} channels, each with a JSON Schema; {total} messages")
    for topic in sorted(counts):
        print(f"  {topic}: {counts[topic]}")
    return 0


if __name__ == "__main__":
    if len(sys.argv) != 2:
        print("usage: read_recording.py FILE.mcap", file=sys.stderr)
        sys.exit(2)
    sys.exit(main(sys.argv[1]))
