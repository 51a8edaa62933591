-- stats runs: each run with its outcome and survival length (bricks placed before it ended).
SELECT
  run_id, design, mode, seed, start_time, outcome, survival_length, steps_total,
  CAST(end_ns - start_ns AS DOUBLE) / 1e9 AS duration_s, truncated, reason
FROM runs
ORDER BY start_ns, run_id
