#!/usr/bin/env python3
"""Opens an agent recording with the Python `mcap` reader and prints one JSON line:
{"topics": {topic: count}, "observations_decoded", "schemas": {topic: schema name}}.

  read_mcap.py FILE.mcap
"""
import json
import sys

from mcap.reader import make_reader


def main():
    counts, schemas, decoded = {}, {}, 0
    with open(sys.argv[1], "rb") as f:
        reader = make_reader(f)
        for schema, channel, message in reader.iter_messages():
            counts[channel.topic] = counts.get(channel.topic, 0) + 1
            schemas[channel.topic] = schema.name if schema else ""
            if channel.topic == "/observations":
                o = json.loads(message.data)
                if len(o["features"]) == 12 and o["candidates"]:
                    decoded += 1
    print(json.dumps({"topics": counts, "observations_decoded": decoded, "schemas": schemas}))


if __name__ == "__main__":
    main()
