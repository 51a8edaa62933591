-- bricks: per brick instance, how often it was handled and how often that failed. An instance is
-- a design's brick: names are per design environment (faucet's `b3_1` and fish_high's `b3_1` are
-- two bricks with their own wear), so it is keyed by design and name.
SELECT
  design, brick, object,
  COUNT(*) AS uses,
  SUM(1 - success) AS failures,
  COUNT(DISTINCT run_id) AS runs,
  MAX(brick_uses) AS max_prior_uses,
  MAX(end_ns) AS last_use_ns
FROM skill_outcomes
WHERE kind = 'atomic' AND brick IS NOT NULL
GROUP BY design, brick, object
