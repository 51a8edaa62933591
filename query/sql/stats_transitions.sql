-- stats transitions: per-transition failure probability s_i → s_j with a Beta(1, 1) prior:
-- posterior mean and 95% equal-tailed credible interval, the evaluator's mean prediction, counts;
-- riskiest first by the interval's lower bound (what the data says the risk is at least), so a
-- transition seen twice without a failure does not outrank one that failed 200 times in 3,000.
SELECT
  level, from_skill, to_skill,
  COUNT(*) AS n,
  SUM(1 - to_success) AS failures,
  beta_mean(SUM(1 - to_success), SUM(to_success), 1.0, 1.0) AS p_fail,
  beta_lower(SUM(1 - to_success), SUM(to_success), 1.0, 1.0, 0.95) AS p_fail_lo,
  beta_upper(SUM(1 - to_success), SUM(to_success), 1.0, 1.0, 0.95) AS p_fail_hi,
  AVG(to_predicted_p_fail) AS predicted_p_fail
FROM transitions
GROUP BY level, from_skill, to_skill
ORDER BY p_fail_lo DESC, p_fail DESC, n DESC, level, from_skill, to_skill
