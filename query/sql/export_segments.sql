-- export_segments: the labeled skill segments of `skillbase export segments` — one row per ended
-- invocation (atomic and meta) with its run's design and mode, the outcome label (`success`),
-- failure mode, whether the failure was noticed, the planner's predicted p_fail, the context
-- columns and full context JSON, and its pre/post-conditions (grounded literals; the failed ones
-- separately): the training table for evaluators and failure classifiers.
SELECT
  i.run_id, r.design, r.mode, r.seed, i.invocation_id, i.parent_id, i.step_index, i.kind, i.skill,
  i.verb, i.meta_skill, i.robot, i.robots, i.object, i.brick, i.policy, i.params,
  i.start_ns, i.end_ns, i.duration_s,
  i.outcome, i.outcome = 'success' AS success, i.failure_mode, i.detected, i.predicted_p_fail,
  i.layer, i.supported, i.brick_uses, i.attempt, i.cluttered, i.context,
  c.pre_conditions, c.post_conditions, c.failed_conditions
FROM invocations i
JOIN runs r ON r.run_id = i.run_id
LEFT JOIN (
  SELECT run_id, invocation_id,
    array_agg(name ORDER BY name) FILTER (WHERE phase = 'pre') AS pre_conditions,
    array_agg(name ORDER BY name) FILTER (WHERE phase = 'post') AS post_conditions,
    array_agg(phase || ':' || name ORDER BY phase, name) FILTER (WHERE NOT passed) AS failed_conditions
  FROM conditions
  GROUP BY run_id, invocation_id
) c ON c.run_id = i.run_id AND c.invocation_id = i.invocation_id
ORDER BY r.start_ns, i.run_id, i.start_ns, i.invocation_id
