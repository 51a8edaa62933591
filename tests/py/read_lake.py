"""Independent read of a skillbase lake with Python `deltalake`, `pyarrow` and DuckDB.

Usage: python read_lake.py LAKE_DIR TABLE [TABLE ...]
Prints JSON: per table, the Delta version, column names and row count as seen by
deltalake/pyarrow, and the row count and column names DuckDB reads from the table's
active Parquet files (with hive partition columns).
"""
import json
import sys

import duckdb
import pyarrow  # noqa: F401  (deltalake hands back pyarrow tables)
from deltalake import DeltaTable


def main(root, tables):
    out = {}
    con = duckdb.connect()
    for name in tables:
        dt = DeltaTable(f"{root}/{name}")
        t = dt.to_pyarrow_table()
        files = dt.file_uris()
        entry = {
            "version": dt.version(),
            "columns": t.column_names,
            "rows": t.num_rows,
            "partition_columns": dt.metadata().partition_columns,
        }
        if files:
            rel = con.read_parquet(files, hive_partitioning=True)
            entry["duckdb_rows"] = rel.aggregate("count(*)").fetchall()[0][0]
            entry["duckdb_columns"] = rel.columns
        else:
            entry["duckdb_rows"] = 0
            entry["duckdb_columns"] = []
        out[name] = entry
    print(json.dumps(out))


if __name__ == "__main__":
    main(sys.argv[1], sys.argv[2:])
