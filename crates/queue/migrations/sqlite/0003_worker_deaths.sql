-- Version 3: attempts ended by a worker's death (its lease expired) are
-- counted apart from attempts that failed on their own; only the latter
-- count against max_attempts, and a separate, higher limit stops a run that
-- keeps killing its workers. `fresh_start` asks the next worker to move
-- the run's checkpoint aside and start over (campaign retry --fresh).

ALTER TABLE runs ADD COLUMN worker_deaths INTEGER NOT NULL DEFAULT 0;
ALTER TABLE runs ADD COLUMN max_worker_deaths INTEGER NOT NULL DEFAULT 10;
ALTER TABLE runs ADD COLUMN fresh_start INTEGER NOT NULL DEFAULT 0;

-- Runs of an older schema counted every expired lease as an attempt:
-- recount them, and give unfinished runs those attempts back.
UPDATE runs SET worker_deaths =
    (SELECT COUNT(*) FROM attempts a WHERE a.run_id = runs.id AND a.outcome = 'lease-expired');
UPDATE runs SET attempts = MAX(attempts - worker_deaths, 0)
    WHERE state IN ('queued', 'running');
