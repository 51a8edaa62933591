"""Writes a foreign MCAP file (no skillbase profile) with the Python `mcap` writer.

Usage: python write_foreign.py OUT.mcap
Channels: two JSON channels with their own jsonschema schemas, one JSON channel without a
schema, and a binary (cbor-tagged) channel. Prints JSON: topic -> list of payloads (as
strings; binary payloads as hex) in log-time order.
"""
import json
import sys

from mcap.writer import Writer


def main(path):
    expected = {}
    with open(path, "wb") as f:
        w = Writer(f)
        w.start(profile="acme", library="acme-logger 0.1")
        s1 = w.register_schema("acme.Pose", "jsonschema", json.dumps({"type": "object"}).encode())
        s2 = w.register_schema("acme.Event", "jsonschema", json.dumps({"type": "object"}).encode())
        channels = {
            "/acme/pose": w.register_channel("/acme/pose", "json", s1, {"frame": "world"}),
            "/acme/events": w.register_channel("/acme/events", "json", s2),
            "/acme/untyped": w.register_channel("/acme/untyped", "json", 0),
            "/acme/blob": w.register_channel("/acme/blob", "cbor", 0),
        }
        t0 = 1_765_000_000_000_000_000
        for i in range(300):
            for k, (topic, cid) in enumerate(channels.items()):
                if topic == "/acme/pose":
                    p = json.dumps({"x": i * 0.5, "y": -i, "q": [0, 0, 0, 1], "unicode": "\u00e9\u4e2d"})
                elif topic == "/acme/events":
                    if i % 7:
                        continue
                    p = json.dumps({"event": f"e{i}", "nested": {"deep": [{"a": i}]}, "null": None})
                elif topic == "/acme/untyped":
                    p = json.dumps([i, str(i), True])
                else:
                    raw = bytes([0xA1, i % 256, 0x00, 0xFF])
                    expected.setdefault(topic, []).append(raw.hex())
                    w.add_message(cid, log_time=t0 + i * 1000 + k, publish_time=t0 + i * 1000, data=raw, sequence=i)
                    continue
                expected.setdefault(topic, []).append(p)
                w.add_message(cid, log_time=t0 + i * 1000 + k, publish_time=t0 + i * 1000, data=p.encode(), sequence=i)
        w.finish()
    print(json.dumps(expected))


if __name__ == "__main__":
    main(sys.argv[1])
