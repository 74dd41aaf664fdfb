#!/usr/bin/env python3
"""A third party reads railcosim's MCAP logs with the `mcap` package from PyPI
(no railcosim code): every channel has a schema; the JSON channels decode
with the standard json module and carry the fields their JSON Schema
requires; a truncated log (a killed logger) reads with the non-seeking
reader up to where it was cut.

    read_log.py complete LOG      -> prints {"channels": {...}, "steps": N}
    read_log.py truncated LOG     -> prints {"steps": N, "error": "..."}
    read_log.py plots LOG         -> prints the JSON channels and their messages in
                                     log order, in live_view.py's shape
"""
import json
import sys

from mcap.reader import NonSeekingReader, make_reader


def check_json(schema, channel, data):
    doc = json.loads(data)
    sch = json.loads(schema.data)
    assert schema.encoding == "jsonschema", schema.encoding
    assert channel.message_encoding == "json", channel.message_encoding
    for field in sch.get("required", []):
        assert field in doc, f"{channel.topic}: no {field} in {doc}"
    return doc


def complete(path):
    counts, steps = {}, 0
    with open(path, "rb") as f:
        reader = make_reader(f)
        summary = reader.get_summary()
        assert summary is not None, "no summary section"
        for ch in summary.channels.values():
            assert ch.schema_id in summary.schemas, f"{ch.topic} has no schema"
        for schema, channel, message in reader.iter_messages():
            counts[channel.topic] = counts.get(channel.topic, 0) + 1
            if channel.message_encoding == "json":
                doc = check_json(schema, channel, message.data)
                if channel.topic == "plot/bridge":
                    # log_time is the simulation time in ns.
                    assert abs(message.log_time * 1e-9 - doc["t_s"]) < 1e-9, (message.log_time, doc)
                    steps = max(steps, message.sequence)
            else:
                assert channel.message_encoding == "railcosim-bincode"
                assert schema.encoding == "railcosim-bincode-layout" and schema.data
        meta = {m.name: dict(m.metadata) for m in reader.iter_metadata()}
        atts = [a.name for a in reader.iter_attachments()]
    print(json.dumps({"channels": counts, "steps": steps, "metadata": sorted(meta),
                      "attachments": atts,
                      "complete": meta.get("railcosim.logger", {}).get("complete")}))


def truncated(path):
    steps, error = 0, None
    with open(path, "rb") as f:
        reader = NonSeekingReader(f)
        try:
            for schema, channel, message in reader.iter_messages(log_time_order=False):
                if channel.topic == "plot/bridge":
                    check_json(schema, channel, message.data)
                    steps = max(steps, message.sequence)
        except Exception as e:  # the cut-off end
            error = f"{type(e).__name__}: {e}"
    print(json.dumps({"steps": steps, "error": error}))


def plots(path):
    channels, messages = {}, {}
    with open(path, "rb") as f:
        reader = make_reader(f)
        for schema, channel, message in reader.iter_messages(log_time_order=False):
            if channel.message_encoding != "json":
                continue
            channels[channel.topic] = {
                "encoding": channel.message_encoding,
                "schemaName": schema.name,
                "schema": schema.data.decode("utf-8"),
                "schemaEncoding": schema.encoding,
            }
            messages.setdefault(channel.topic, []).append(
                [message.log_time, message.data.decode("utf-8")]
            )
    print(json.dumps({"channels": channels, "messages": messages}))


if __name__ == "__main__":
    {"complete": complete, "truncated": truncated, "plots": plots}[sys.argv[1]](sys.argv[2])
