-- train_runs: every visible run in start order (the held-out split takes the most recent ones).
SELECT run_id, start_ns, design, outcome, survival_length, steps_total, reason
FROM runs
ORDER BY start_ns, run_id
