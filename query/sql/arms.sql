-- arms: bandit arms = context × algorithm. The context is the atomic skill, its robot and whether
-- the motion ran near the structure (cluttered); the algorithm is the policy (e.g. the transit
-- planner). Pulls, successes, and the mean and sample variance of the duration.
SELECT
  skill, robot, COALESCE(cluttered, false) AS cluttered, COALESCE(policy, '') AS policy,
  COUNT(*) AS pulls,
  SUM(success) AS successes,
  AVG(duration_s) AS mean_duration_s,
  COALESCE(VAR_SAMP(duration_s), 0.0) AS var_duration_s
FROM outcomes
WHERE kind = 'atomic'
GROUP BY skill, robot, COALESCE(cluttered, false), COALESCE(policy, '')
