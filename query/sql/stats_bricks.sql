-- stats bricks: brick wear ranking — failures per use, most worn first (a brick is a design's brick).
SELECT
  design, brick, object, uses, failures, runs, max_prior_uses,
  beta_mean(failures, uses - failures, 1.0, 1.0) AS p_fail,
  last_use_ns
FROM bricks
ORDER BY p_fail DESC, uses DESC, design, brick
