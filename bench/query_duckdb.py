"""DuckDB side of `skillbase bench query`: the same SQL on the same Parquet files, in step.

Usage: python query_duckdb.py LAKE_DIR SQL_DIR
Registers every lake table as a view over its active Parquet files (Python `deltalake` lists
them; hive partitioning gives the partition columns), the visible-row views (unfiltered where the
registry's row counts show every row is visible, as in skillbase's session) and the views of
SQL_DIR (outcomes, skill_outcomes, transitions, bricks, arms) exactly as skillbase defines them,
then prints {"ready": true} and serves: each stdin line is {"sql": "..."}, answered by one line
{"seconds": s, "rows": n} (one timed execution) or {"error": "..."}. skillbase alternates its own
runs with these, so both engines see the same moments of a shared, noisy machine. The
statistical functions are DuckDB macros: beta_mean and Wilson exact; beta_lower/beta_upper a
normal approximation (they run on the few aggregated rows only, off the hot path).
"""
import json
import os
import sys
import time

import duckdb
from deltalake import DeltaTable

TABLES = ["runs", "invocations", "conditions", "joint_states", "wrenches", "commands",
          "perception", "logs", "messages", "files"]
VISIBLE = ("SELECT sha256 FROM files WHERE status IN ('ingested', 'truncated') "
           "AND sha256 NOT IN (SELECT supersedes FROM files WHERE supersedes IS NOT NULL)")
MACROS = """
CREATE MACRO beta_mean(s, f, a, b) AS (a + s) / (a + s + b + f);
CREATE MACRO _beta_sd(s, f, a, b) AS sqrt((a + s) * (b + f) / (pow(a + s + b + f, 2) * (a + s + b + f + 1)));
CREATE MACRO beta_lower(s, f, a, b, level) AS greatest(0.0, beta_mean(s, f, a, b) - 1.959963984540054 * _beta_sd(s, f, a, b));
CREATE MACRO beta_upper(s, f, a, b, level) AS least(1.0, beta_mean(s, f, a, b) + 1.959963984540054 * _beta_sd(s, f, a, b));
CREATE MACRO _wz(level) AS 1.959963984540054;
CREATE MACRO wilson_lower(s, n, level) AS greatest(0.0, ((s / n) + _wz(level) ^ 2 / (2 * n) - _wz(level) * sqrt(((s / n) * (1 - s / n) + _wz(level) ^ 2 / (4 * n)) / n)) / (1 + _wz(level) ^ 2 / n));
CREATE MACRO wilson_upper(s, n, level) AS least(1.0, ((s / n) + _wz(level) ^ 2 / (2 * n) + _wz(level) * sqrt(((s / n) * (1 - s / n) + _wz(level) ^ 2 / (4 * n)) / n)) / (1 + _wz(level) ^ 2 / n));
"""


def main(lake, sql_dir):
    con = duckdb.connect()
    con.execute(f"SET threads TO {os.cpu_count()}")
    for stmt in MACROS.strip().split(";\n"):
        if stmt.strip():
            con.execute(stmt)
    for name in TABLES:
        files = DeltaTable(os.path.join(lake, name)).file_uris()
        raw = "files" if name == "files" else f"lake_{name}"
        if files:
            listed = ", ".join("'" + f.replace("'", "''") + "'" for f in files)
            con.execute(f"CREATE VIEW {raw} AS SELECT * FROM read_parquet([{listed}], hive_partitioning = true)")
        else:
            con.execute(f"CREATE VIEW {raw} AS SELECT NULL::VARCHAR AS file_sha256 WHERE false")
    # as skillbase's session does: a table holding exactly the rows its visible files registered
    # (files.rows summed over the visible files) is read without the per-row registry filter
    expected = {}
    for (rows,) in con.execute(f"SELECT rows FROM files WHERE sha256 IN ({VISIBLE})").fetchall():
        for t, n in json.loads(rows).items():
            expected[t] = expected.get(t, 0) + n
    for name in TABLES[:-1]:
        (total,) = con.execute(f"SELECT COUNT(*) FROM lake_{name}").fetchone()
        if total == expected.get(name, 0):
            con.execute(f"CREATE VIEW {name} AS SELECT * FROM lake_{name}")
        else:
            con.execute(f"CREATE VIEW {name} AS SELECT * FROM lake_{name} WHERE file_sha256 IN ({VISIBLE})")
    for view in ["outcomes", "skill_outcomes", "transitions", "bricks", "arms"]:
        with open(os.path.join(sql_dir, f"{view}.sql")) as f:
            con.execute(f"CREATE VIEW {view} AS {f.read()}")
    print(json.dumps({"ready": True}), flush=True)
    for line in sys.stdin:
        if not line.strip():
            continue
        try:
            sql = json.loads(line)["sql"]
            t0 = time.perf_counter()
            rows = len(con.execute(sql).fetchall())
            reply = {"seconds": time.perf_counter() - t0, "rows": rows}
        except Exception as e:  # the bench reports it with the query's name
            reply = {"error": str(e)}
        print(json.dumps(reply), flush=True)


if __name__ == "__main__":
    main(sys.argv[1], sys.argv[2])
