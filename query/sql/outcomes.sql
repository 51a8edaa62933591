-- outcomes: one row per invocation (atomic and meta), every column of `invocations` plus
-- success: 1 for `success`, 0 otherwise (failure or aborted). The analyses that need nothing of
-- the run (skills, bricks, arms) read this instead of skill_outcomes: no join with runs.
SELECT *, CASE WHEN outcome = 'success' THEN 1 ELSE 0 END AS success
FROM invocations
