"""Independent check of a skillbase MCAP file with the Python `mcap` reader and `jsonschema`.

Usage: python check_mcap.py FILE.mcap
Prints a JSON summary; exits non-zero if a channel lacks a schema or a payload does not validate.
"""
import json
import sys

import jsonschema
from mcap.reader import make_reader


def main(path):
    problems = []
    counts = {}
    validators = {}
    with open(path, "rb") as f:
        reader = make_reader(f)
        summary = reader.get_summary()
        header = reader.get_header()
        for ch in summary.channels.values():
            sc = summary.schemas.get(ch.schema_id)
            if sc is None or sc.encoding != "jsonschema" or not sc.data:
                problems.append(f"channel {ch.topic} has no jsonschema schema")
                continue
            schema = json.loads(sc.data)
            jsonschema.Draft202012Validator.check_schema(schema)
            validators[ch.id] = (sc.name, jsonschema.Draft202012Validator(schema))
        for schema, channel, message in reader.iter_messages():
            counts[channel.topic] = counts.get(channel.topic, 0) + 1
            name, v = validators[channel.id]
            payload = json.loads(message.data)
            errs = list(v.iter_errors(payload))
            if errs:
                problems.append(f"{channel.topic} @ {message.log_time}: {errs[0].message}")
        metadata = {m.name: dict(m.metadata) for m in reader.iter_metadata()}
        attachments = sorted(a.name for a in reader.iter_attachments())
    out = {
        "profile": header.profile,
        "library": header.library,
        "schemas": sorted({s.name for s in summary.schemas.values()}),
        "counts": counts,
        "metadata": metadata,
        "attachments": attachments,
        "problems": problems[:20],
    }
    print(json.dumps(out))
    return 1 if problems else 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1]))
