-- skill_outcomes: one row per invocation (atomic and meta) with its run's design, mode and
-- outcome, and success (from the `outcomes` view: 1 for `success`, 0 otherwise).
SELECT
  o.run_id, r.design, r.mode, r.start_time AS run_start, o.invocation_id, o.parent_id,
  o.next_invocation_id, o.step_index,
  o.kind, o.skill, o.verb, o.meta_skill, o.robot, o.object, o.brick, o.policy, o.outcome,
  o.failure_mode, o.duration_s, o.predicted_p_fail, o.layer, o.supported, o.brick_uses, o.attempt,
  o.cluttered, o.start_ns, o.end_ns, o.success
FROM outcomes o
JOIN runs r ON r.run_id = o.run_id
