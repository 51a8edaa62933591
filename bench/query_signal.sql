-- bench signal aggregation: contact forces per skill — every wrench sample joined to the
-- invocation that was active (run_id, invocation_id), mean and peak |fz| per skill.
SELECT i.skill, COUNT(*) AS samples, AVG(w.fz) AS mean_fz, MAX(ABS(w.fz)) AS peak_abs_fz
FROM wrenches w
JOIN invocations i ON i.run_id = w.run_id AND i.invocation_id = w.invocation_id
GROUP BY i.skill
ORDER BY i.skill
