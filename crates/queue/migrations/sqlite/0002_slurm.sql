-- Version 2: where workers run (Slurm job and array task) and the Slurm
-- job arrays submitted for each campaign.

ALTER TABLE workers ADD COLUMN slurm_job TEXT;   -- "JOBID_TASK" of an array task, NULL outside Slurm

CREATE TABLE slurm_jobs (
    id            INTEGER PRIMARY KEY,
    campaign_id   INTEGER NOT NULL REFERENCES campaigns(id),
    job_id        TEXT    NOT NULL,             -- as printed by sbatch --parsable
    workers       INTEGER NOT NULL,             -- array size
    time_limit_s  INTEGER NOT NULL,
    partition     TEXT,
    account       TEXT,
    script        TEXT    NOT NULL,             -- the sbatch script as submitted
    submitted_at  INTEGER NOT NULL
);
CREATE INDEX slurm_jobs_by_campaign ON slurm_jobs (campaign_id);
