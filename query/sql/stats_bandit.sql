-- stats bandit: per arm (context × algorithm) pulls, success rate, mean duration, the Beta(1, 1)
-- posterior (alpha, beta) of the success probability and the UCB1 index
-- mean + sqrt(2 ln N / n), N = pulls of all arms of the same context.
SELECT
  skill, robot, cluttered, policy, pulls, successes,
  CAST(successes AS DOUBLE) / pulls AS success_rate,
  mean_duration_s, var_duration_s,
  1.0 + successes AS alpha,
  1.0 + pulls - successes AS beta,
  CAST(successes AS DOUBLE) / pulls
    + SQRT(2.0 * LN(CAST(SUM(pulls) OVER (PARTITION BY skill, robot, cluttered) AS DOUBLE)) / pulls) AS ucb
FROM arms
ORDER BY skill, robot, cluttered, ucb DESC
