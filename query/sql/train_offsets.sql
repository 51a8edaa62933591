-- train_offsets: the wrist camera's tool-offset estimates (m), per robot in time order — the
-- observations of the calibration corrector's Kalman filter.
SELECT p.run_id, r.start_ns AS run_start_ns, p.robot, p.log_ns, p.offset_x, p.offset_y
FROM perception p
JOIN runs r ON r.run_id = p.run_id
WHERE p.kind = 'tool_offset' AND p.offset_x IS NOT NULL AND p.offset_y IS NOT NULL
ORDER BY r.start_ns, p.run_id, p.robot, p.log_ns
