-- transitions: per run, every invocation paired with the next invocation it hands over to —
-- s_i → s_j — at the atomic level (the same robot's next atomic skill, e.g. Pick → Place) and at
-- the meta level (the next meta skill of the run, e.g. PickAndPlace → PickAndPlace). s_j's outcome
-- says whether the transition succeeded. An invocation that failed ends its robot's sequence
-- (its run), so it has no successor.
--
-- The ingest links each invocation to its successor (`invocations.next_invocation_id`: within a
-- lane, the robot for atomic invocations and the whole run for meta ones, ordered by start time
-- and id). A file is one run, so the pairing is known when the file is read; here it is an
-- equi-join instead of a window over every run, which is what made this view slow
-- (DataFusion's window operator pays per partition and per expression).
SELECT
  f.run_id, f.design, f.kind AS level, f.robot, f.invocation_id AS from_id, f.skill AS from_skill,
  f.step_index AS from_step, t.invocation_id AS to_id, t.skill AS to_skill, t.step_index AS to_step,
  t.outcome AS to_outcome, t.failure_mode AS to_failure_mode, t.predicted_p_fail AS to_predicted_p_fail,
  t.start_ns AS to_start_ns,
  CASE WHEN t.outcome = 'success' THEN 1 ELSE 0 END AS to_success
FROM skill_outcomes f
JOIN invocations t ON t.run_id = f.run_id AND t.invocation_id = f.next_invocation_id
WHERE f.outcome = 'success'
