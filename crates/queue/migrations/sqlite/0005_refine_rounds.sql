-- Version 5: `campaign refine` rounds. Each round of a campaign adds runs
-- where the study is least certain (a Ψ inside Ψ_crit's interval, or more
-- seeds where k's interval is widest); the round is recorded with why, and
-- its runs carry the round's number, so that resubmitting the campaign's
-- file (which does not list them) still finds every run it lists.

CREATE TABLE refine_rounds (
    id          INTEGER PRIMARY KEY,
    campaign_id INTEGER NOT NULL REFERENCES campaigns(id),
    round       INTEGER NOT NULL,
    domain      TEXT NOT NULL,
    shape       TEXT NOT NULL,
    target      TEXT NOT NULL,      -- psi-crit | k
    record_json TEXT NOT NULL,      -- the state before the round and each pick with its reason
    created_at  INTEGER NOT NULL,
    UNIQUE (campaign_id, round)
);

ALTER TABLE runs ADD COLUMN refine_round INTEGER;  -- NULL: a run of the campaign file
