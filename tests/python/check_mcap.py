#!/usr/bin/env python3
"""Opens an MCAP file this project writes (a server log, an agent recording) with the Python
`mcap` reader and checks every message against a schema nobody here wrote:

- a `foxglove.*` channel must be protobuf, its schema record must describe the message exactly
  as Foxglove's own Python package does (`foxglove-schemas-protobuf`: the same message and
  field descriptors), and each message must parse with Foxglove's class with no unknown field
  anywhere, and decode to the same values through `mcap-protobuf-support`, which reads the
  descriptor stored in the file;
- any other channel must be JSON with a JSON Schema, and each message must parse as JSON.

Prints one JSON line:

  {"channels": [{"id", "topic", "schema", "schema_encoding", "message_encoding"}],
   "messages": {topic: count}, "checked": {schema name: count}, "errors": [text, ...],
   "stats": {topic: {...}}}

`stats` holds, per Foxglove topic, a few values the tests compare with what was written (point
counts, frame ids, child frame ids, entity counts). Exits 1 when any check fails.

  check_mcap.py FILE.mcap
"""
import importlib
import json
import sys

from google.protobuf import descriptor_pb2, json_format
from google.protobuf.unknown_fields import UnknownFieldSet
from mcap.reader import make_reader
from mcap_protobuf.decoder import DecoderFactory

MAX_ERRORS = 20


def foxglove_class(schema_name):
    """Foxglove's own generated class for `foxglove.Name`, or None."""
    short = schema_name.split(".", 1)[1]
    try:
        module = importlib.import_module(f"foxglove_schemas_protobuf.{short}_pb2")
    except ImportError:
        return None
    return getattr(module, short, None)


def repeated(field) -> bool:
    """Whether `field` is repeated (protobuf 7 dropped `label` for `is_repeated`)."""
    if hasattr(field, "is_repeated"):
        return field.is_repeated
    return field.label == field.LABEL_REPEATED


def unknown_fields(message, path="") -> list:
    """Paths of the unknown fields in `message` and its sub-messages."""
    out = []
    if len(UnknownFieldSet(message)) > 0:
        out.append(path or "<root>")
    for field, value in message.ListFields():
        if field.type != field.TYPE_MESSAGE:
            continue
        if repeated(field):
            for i, v in enumerate(value):
                out.extend(unknown_fields(v, f"{path}.{field.name}[{i}]"))
        else:
            out.extend(unknown_fields(value, f"{path}.{field.name}"))
    return out


def stored_descriptor(schema):
    """The DescriptorProto of `schema.name` in the FileDescriptorSet the file stores."""
    fds = descriptor_pb2.FileDescriptorSet.FromString(schema.data)
    package, _, name = schema.name.rpartition(".")
    for f in fds.file:
        if f.package == package:
            for m in f.message_type:
                if m.name == name:
                    return m, fds
    return None, fds


def without_json_names(proto):
    """`proto` without the fields' `json_name`, which protoc derives from the field name and
    which Python's `CopyToProto` leaves out."""
    proto = descriptor_pb2.DescriptorProto.FromString(proto.SerializeToString())
    todo = [proto]
    while todo:
        m = todo.pop()
        for f in m.field:
            f.ClearField("json_name")
        todo.extend(m.nested_type)
    return proto


def check_schema(schema, cls, errors):
    """The stored descriptors of the message and of every message it uses equal Foxglove's."""
    mine, fds = stored_descriptor(schema)
    if mine is None:
        errors.append(f"{schema.name}: not in the schema's FileDescriptorSet")
        return
    stored = {f"{f.package}.{m.name}": m for f in fds.file for m in f.message_type}
    todo, seen = [cls.DESCRIPTOR], set()
    while todo:
        d = todo.pop()
        if d.full_name in seen:
            continue
        seen.add(d.full_name)
        proto = descriptor_pb2.DescriptorProto()
        d.CopyToProto(proto)
        if d.full_name.startswith("google.protobuf."):
            continue  # well-known types: the file may carry them or not
        got = stored.get(d.full_name)
        if got is None:
            errors.append(f"{schema.name}: {d.full_name} missing from the stored schema")
        elif without_json_names(got) != without_json_names(proto):
            errors.append(
                f"{schema.name}: stored {d.full_name} differs from Foxglove's: "
                f"{got.SerializeToString().hex()} against {proto.SerializeToString().hex()}"
            )
        todo.extend(f.message_type for f in d.fields if f.message_type is not None)


def stats_of(schema_name, msg, acc):
    if schema_name == "foxglove.PointCloud":
        acc.setdefault("points", []).append(len(msg.data) // max(msg.point_stride, 1))
        acc.setdefault("frame_ids", set()).add(msg.frame_id)
        acc.setdefault("fields", set()).add(",".join(f.name for f in msg.fields))
    elif schema_name == "foxglove.FrameTransform":
        acc.setdefault("children", set()).add(f"{msg.parent_frame_id}>{msg.child_frame_id}")
    elif schema_name == "foxglove.SceneUpdate":
        acc["entities"] = acc.get("entities", 0) + len(msg.entities)
        acc["deletions"] = acc.get("deletions", 0) + len(msg.deletions)
    elif schema_name == "foxglove.Log":
        acc.setdefault("names", set()).add(msg.name)


def main():
    channels, counts, checked, errors, stats = {}, {}, {}, [], {}
    decoders = DecoderFactory()
    classes, decode_fns = {}, {}
    with open(sys.argv[1], "rb") as f:
        reader = make_reader(f)
        for schema, channel, message in reader.iter_messages():
            name = schema.name if schema else ""
            if channel.id not in channels:
                channels[channel.id] = {
                    "id": channel.id,
                    "topic": channel.topic,
                    "schema": name,
                    "schema_encoding": schema.encoding if schema else "",
                    "message_encoding": channel.message_encoding,
                }
                if name.startswith("foxglove."):
                    cls = foxglove_class(name)
                    if cls is None:
                        errors.append(f"{channel.topic}: {name} is not one of Foxglove's schemas")
                    elif schema.encoding != "protobuf" or channel.message_encoding != "protobuf":
                        errors.append(f"{channel.topic}: {name} is not protobuf")
                    else:
                        before = len(errors)
                        check_schema(schema, cls, errors)
                        if len(errors) == before:
                            classes[channel.id] = cls
                            decode_fns[channel.id] = decoders.decoder_for("protobuf", schema)
                elif schema is not None:
                    if schema.encoding != "jsonschema" or channel.message_encoding != "json":
                        errors.append(f"{channel.topic}: {name} is neither Foxglove's nor JSON")
                    else:
                        try:
                            json.loads(schema.data)
                        except ValueError:
                            errors.append(f"{channel.topic}: its JSON Schema does not parse")
            counts[channel.topic] = counts.get(channel.topic, 0) + 1
            where = f"{channel.topic} #{message.sequence}"
            if channel.id in classes:
                cls = classes[channel.id]
                try:
                    theirs = cls.FromString(message.data)
                except Exception as e:  # noqa: BLE001 - any parse failure is the finding
                    errors.append(f"{where}: does not parse as Foxglove's {name}: {e}")
                    continue
                unknown = unknown_fields(theirs)
                if unknown:
                    errors.append(f"{where}: fields unknown to Foxglove's {name} at {unknown}")
                stored = decode_fns[channel.id](message.data)
                if json_format.MessageToDict(stored) != json_format.MessageToDict(theirs):
                    errors.append(f"{where}: the stored schema decodes it differently")
                stats_of(name, theirs, stats.setdefault(channel.topic, {}))
            elif channels[channel.id]["message_encoding"] == "json":
                try:
                    json.loads(message.data)
                except ValueError:
                    errors.append(f"{where}: not JSON")
                    continue
            else:
                continue  # its channel's schema already failed
            checked[name] = checked.get(name, 0) + 1
    for acc in stats.values():
        for k, v in acc.items():
            if isinstance(v, set):
                acc[k] = sorted(v)
    print(json.dumps({
        "channels": [channels[k] for k in sorted(channels)],
        "messages": counts,
        "checked": checked,
        "errors": errors[:MAX_ERRORS],
        "error_count": len(errors),
        "stats": stats,
    }))
    return 0 if not errors else 1


if __name__ == "__main__":
    sys.exit(main())
