-- Version 4: a running run's whole progress.json (particle-steps and wall
-- time so far, the step its phase began at), for its ETA from the plan's
-- phase model over its own rate (campaign status, src/campaign/run_eta.rs).

ALTER TABLE runs ADD COLUMN progress_json TEXT;
