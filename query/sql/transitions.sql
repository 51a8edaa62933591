-- transitions: per run, every invocation paired with the next invocation it hands over to —
-- s_i → s_j — at the atomic level (the same robot's next atomic skill, e.g. Pick → Place) and at
-- the meta level (the next meta skill of the run, e.g. PickAndPlace → PickAndPlace). s_j's outcome
-- says whether the transition succeeded. An invocation that failed ends its robot's sequence
-- (its run), so it has no successor.
--
-- A lane is what orders a sequence: the robot for atomic invocations, the whole run for meta
-- ones. The window runs over each run's rows ordered by lane and start time, and the successor
-- counts only while it is in the same lane (the last row of a lane has none). One window
-- partition per run, not per run × level × robot, and one LEAD per column a query uses:
-- DataFusion's window operator pays per partition and per expression, and this is the same
-- pairing at about half the cost.
WITH laned AS (
  SELECT *, CASE WHEN kind = 'atomic' THEN 'atomic ' || robot ELSE 'meta' END AS lane FROM skill_outcomes
),
ordered AS (
  SELECT
    run_id, design, kind AS level, lane, robot, invocation_id AS from_id, skill AS from_skill,
    step_index AS from_step, outcome AS from_outcome,
    LEAD(lane) OVER w AS to_lane,
    LEAD(invocation_id) OVER w AS to_id,
    LEAD(skill) OVER w AS to_skill,
    LEAD(step_index) OVER w AS to_step,
    LEAD(outcome) OVER w AS to_outcome,
    LEAD(failure_mode) OVER w AS to_failure_mode,
    LEAD(predicted_p_fail) OVER w AS to_predicted_p_fail,
    LEAD(start_ns) OVER w AS to_start_ns
  FROM laned
  WINDOW w AS (PARTITION BY run_id ORDER BY lane, start_ns, invocation_id)
)
SELECT
  run_id, design, level, robot, from_id, from_skill, from_step, to_id, to_skill, to_step,
  to_outcome, to_failure_mode, to_predicted_p_fail, to_start_ns,
  CASE WHEN to_outcome = 'success' THEN 1 ELSE 0 END AS to_success
FROM ordered
WHERE from_outcome = 'success' AND to_lane = lane
