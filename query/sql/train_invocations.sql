-- train_invocations: the evaluators' training rows — every ended atomic invocation with its run's
-- start (for the time-ordered held-out split), its context columns and the full context JSON,
-- and for a structure check (AnomalyCheck) whether the third-view camera raised an alarm (its
-- `structure_anomaly` reading's label is false), with its start and end (the gap after an alarm
-- is the cell's intervention pause). Ordered by run start, then run, then time, so fits are
-- deterministic.
SELECT
  i.run_id, r.start_ns AS run_start_ns, r.design, i.invocation_id, i.start_ns, i.end_ns, i.step_index, i.skill, i.meta_skill,
  i.robot, i.brick, i.policy, i.outcome, i.failure_mode, i.detected, i.duration_s, i.predicted_p_fail,
  i.layer, i.supported, i.brick_uses, i.attempt, i.cluttered, i.context,
  NOT a.label AS alarm
FROM invocations i
JOIN runs r ON r.run_id = i.run_id
LEFT JOIN (
  SELECT run_id, invocation_id, label FROM perception WHERE kind = 'structure_anomaly' AND label IS NOT NULL
) a ON a.run_id = i.run_id AND a.invocation_id = i.invocation_id
WHERE i.kind = 'atomic'
ORDER BY r.start_ns, i.run_id, i.start_ns, i.invocation_id
