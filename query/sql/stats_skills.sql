-- stats skills: per-skill success by robot and context (target layer, supported, cluttered),
-- with the Wilson 95% interval of the success rate.
SELECT
  kind, skill, robot, layer, supported, cluttered,
  COUNT(*) AS n,
  SUM(success) AS successes,
  CAST(SUM(success) AS DOUBLE) / COUNT(*) AS success_rate,
  wilson_lower(SUM(success), COUNT(*), 0.95) AS rate_lo,
  wilson_upper(SUM(success), COUNT(*), 0.95) AS rate_hi,
  AVG(duration_s) AS mean_duration_s
FROM outcomes
GROUP BY kind, skill, robot, layer, supported, cluttered
ORDER BY success_rate ASC, n DESC, kind, skill, robot
