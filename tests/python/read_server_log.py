#!/usr/bin/env python3
"""Opens a Cartomatic server log (server/src/log/) with the Python `mcap` reader and prints
one JSON line:

  {"channels": [{"id", "topic", "schema", "schema_encoding", "message_encoding"}],
   "messages": {topic: count}, "bad_json": N, "bad_json_topics": {topic: count},
   "schemas_parse": bool}

`bad_json` counts messages whose data is not JSON; `schemas_parse` is true when every schema is
valid JSON. Exits 1 when either check fails.

  read_server_log.py FILE.mcap
"""
import json
import sys

from mcap.reader import make_reader


def main():
    channels, counts, bad, schemas_parse = {}, {}, {}, True
    with open(sys.argv[1], "rb") as f:
        reader = make_reader(f)
        for schema, channel, message in reader.iter_messages():
            if channel.id not in channels:
                channels[channel.id] = {
                    "id": channel.id,
                    "topic": channel.topic,
                    "schema": schema.name if schema else "",
                    "schema_encoding": schema.encoding if schema else "",
                    "message_encoding": channel.message_encoding,
                }
                if schema is not None:
                    try:
                        json.loads(schema.data)
                    except ValueError:
                        schemas_parse = False
            counts[channel.topic] = counts.get(channel.topic, 0) + 1
            try:
                json.loads(message.data)
            except ValueError:
                bad[channel.topic] = bad.get(channel.topic, 0) + 1
    bad_total = sum(bad.values())
    print(json.dumps({
        "channels": [channels[k] for k in sorted(channels)],
        "messages": counts,
        "bad_json": bad_total,
        "bad_json_topics": bad,
        "schemas_parse": schemas_parse,
    }))
    return 0 if bad_total == 0 and schemas_parse else 1


if __name__ == "__main__":
    sys.exit(main())
