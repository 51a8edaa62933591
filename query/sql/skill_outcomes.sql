-- skill_outcomes: one row per invocation (atomic and meta) with its run's design, mode and outcome.
-- success is 1 for `success`, 0 otherwise (failure or aborted).
SELECT
  i.run_id, r.design, r.mode, r.start_time AS run_start, i.invocation_id, i.parent_id,
  i.next_invocation_id, i.step_index,
  i.kind, i.skill, i.verb, i.meta_skill, i.robot, i.object, i.brick, i.policy, i.outcome,
  i.failure_mode, i.duration_s, i.predicted_p_fail, i.layer, i.supported, i.brick_uses, i.attempt,
  i.cluttered, i.start_ns, i.end_ns,
  CASE WHEN i.outcome = 'success' THEN 1 ELSE 0 END AS success
FROM invocations i
JOIN runs r ON r.run_id = i.run_id
