"""Python baseline for `skillbase bench ingest`: the Python `mcap` reader plus pyarrow.

Usage: python ingest_baseline.py OUT_DIR FILE.mcap [FILE.mcap ...]

For every file: read every message with `mcap.reader.make_reader(...).iter_messages()`, parse its
JSON payload with `json.loads`, collect the rows per topic and write one zstd Parquet file per
topic and file with `pyarrow.parquet.write_table` (nested JSON becomes nested Arrow columns).
This is what a team would write in an afternoon; it does less than `skillbase ingest` (no
registry, no transactions, no per-invocation tables). Prints JSON: files, bytes, messages, seconds.
"""
import json
import os
import sys
import time

import pyarrow as pa
import pyarrow.parquet as pq
from mcap.reader import make_reader


def main(out_dir, files):
    os.makedirs(out_dir, exist_ok=True)
    t0 = time.perf_counter()
    total_bytes = 0
    messages = 0
    for n, path in enumerate(files):
        total_bytes += os.path.getsize(path)
        per_topic = {}
        with open(path, "rb") as f:
            for _schema, channel, message in make_reader(f).iter_messages():
                messages += 1
                if channel.message_encoding == "json":
                    row = json.loads(message.data)
                    if not isinstance(row, dict):
                        row = {"value": row}
                else:
                    row = {"payload": message.data}
                row["log_time"] = message.log_time
                per_topic.setdefault(channel.topic, []).append(row)
        for topic, rows in per_topic.items():
            table = pa.Table.from_pylist(rows)
            name = topic.strip("/").replace("/", "_") or "root"
            pq.write_table(table, os.path.join(out_dir, f"{n:05}-{name}.parquet"), compression="zstd")
    seconds = time.perf_counter() - t0
    print(json.dumps({"files": len(files), "bytes": total_bytes, "messages": messages, "seconds": seconds}))


if __name__ == "__main__":
    main(sys.argv[1], sys.argv[2:])
