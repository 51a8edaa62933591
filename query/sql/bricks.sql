-- bricks: per brick instance, how often it was handled and how often that failed.
SELECT
  brick, object,
  COUNT(*) AS uses,
  SUM(1 - success) AS failures,
  COUNT(DISTINCT run_id) AS runs,
  MAX(brick_uses) AS max_prior_uses,
  MAX(end_ns) AS last_use_ns
FROM outcomes
WHERE kind = 'atomic' AND brick IS NOT NULL
GROUP BY brick, object
