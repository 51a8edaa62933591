-- train_watermark: the visible source files (their sha256), sorted: what a retrain saw.
SELECT sha256 FROM files ORDER BY sha256
