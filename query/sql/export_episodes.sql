-- export_episodes: the candidate episodes of `skillbase export lerobot` — every run
-- (`level = 'run'`; a run cut off before its end has no end_ns and no outcome, and the export
-- counts and skips it), meta invocation (`'meta'`) and atomic invocation (`'atomic'`), with the time
-- span the frames cover, the outcome label and what the task string is generated from (skill,
-- verb, robots, brick, context JSON with `brick_label` and `target`). `--episode` picks a level and
-- `--where` is a filter over these columns, e.g. `skill = 'Pick' AND design = 'tower'`.
SELECT
  'run' AS level, r.run_id, CAST(NULL AS BIGINT) AS invocation_id, r.design, r.mode,
  CAST(NULL AS INT) AS step_index, 'Run' AS skill, 'assemble' AS verb,
  CAST(NULL AS VARCHAR) AS meta_skill, CAST(NULL AS VARCHAR) AS robot, '' AS robots,
  CAST(NULL AS VARCHAR) AS brick, CAST(NULL AS VARCHAR) AS policy, '{}' AS context,
  r.start_ns, r.end_ns, r.outcome, r.reason AS failure_mode, r.start_ns AS run_start_ns
FROM runs r
UNION ALL
SELECT
  i.kind AS level, i.run_id, i.invocation_id, r.design, r.mode,
  i.step_index, i.skill, i.verb,
  i.meta_skill, i.robot, array_to_string(i.robots, ',') AS robots,
  i.brick, i.policy, i.context,
  i.start_ns, i.end_ns, i.outcome, i.failure_mode, r.start_ns AS run_start_ns
FROM invocations i
JOIN runs r ON r.run_id = i.run_id
