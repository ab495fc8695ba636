-- Campaign queue schema, version 1. Times are Unix milliseconds (UTC).
-- Never edit a migration once it has landed: add a new one.

CREATE TABLE campaigns (
    id            INTEGER PRIMARY KEY,
    name          TEXT    NOT NULL UNIQUE,
    description   TEXT,
    spec_toml     TEXT    NOT NULL,           -- the campaign file as submitted
    spec_hash     TEXT    NOT NULL,           -- SHA-256 of spec_toml
    code_version  TEXT    NOT NULL,
    threads_per_run INTEGER NOT NULL,
    created_at    INTEGER NOT NULL,
    updated_at    INTEGER NOT NULL
);

CREATE TABLE runs (
    id              INTEGER PRIMARY KEY,
    campaign_id     INTEGER NOT NULL REFERENCES campaigns(id),
    run_key         TEXT    NOT NULL,          -- SHA-256 of the canonical RunSpec
    spec_json       TEXT    NOT NULL,
    domain          TEXT    NOT NULL,
    shape           TEXT    NOT NULL,
    psi             REAL    NOT NULL,
    seed            INTEGER NOT NULL,
    state           TEXT    NOT NULL DEFAULT 'queued'
                    CHECK (state IN ('queued', 'running', 'done', 'failed', 'cancelled')),
    attempts        INTEGER NOT NULL DEFAULT 0,
    max_attempts    INTEGER NOT NULL,
    lease_owner     TEXT,
    lease_token     TEXT,
    lease_expires_at INTEGER,
    next_attempt_at INTEGER NOT NULL DEFAULT 0,
    phase           TEXT,
    fraction        REAL,
    sim_time_s      REAL,
    started_at      INTEGER,                    -- start of the current attempt
    last_error      TEXT,
    updated_at      INTEGER NOT NULL,
    UNIQUE (campaign_id, run_key)
);
CREATE INDEX runs_by_state ON runs (state, next_attempt_at);
CREATE INDEX runs_by_campaign ON runs (campaign_id, state);

CREATE TABLE attempts (
    id          INTEGER PRIMARY KEY,
    run_id      INTEGER NOT NULL REFERENCES runs(id),
    number      INTEGER NOT NULL,
    worker_id   TEXT    NOT NULL,
    host        TEXT    NOT NULL,
    pid         INTEGER NOT NULL,
    lease_token TEXT    NOT NULL UNIQUE,
    started_at  INTEGER NOT NULL,
    ended_at    INTEGER,
    outcome     TEXT,       -- done | failed | interrupted | lease-lost | lease-expired
    error       TEXT
);
CREATE INDEX attempts_by_run ON attempts (run_id);

CREATE TABLE results (
    run_id              INTEGER PRIMARY KEY REFERENCES runs(id),
    n_particles         INTEGER NOT NULL,
    steps               INTEGER NOT NULL,
    packing_fraction    REAL,
    coordination_number REAL,
    k                   REAL,
    k_ci_low            REAL,
    k_ci_high           REAL,
    k_mle               REAL,
    shape_type          TEXT,
    top_wall_force_n    REAL,
    bottom_wall_force_n REAL,
    side_wall_force_n   REAL,
    height_over_width   REAL,
    max_overlap_over_d  REAL,
    final_state_hash    TEXT NOT NULL,
    wall_time_s         REAL,
    sim_time_s          REAL,
    particle_steps_per_s REAL,
    result_json         TEXT NOT NULL,          -- the whole result.json
    created_at          INTEGER NOT NULL
);

CREATE TABLE workers (
    id             TEXT    PRIMARY KEY,
    host           TEXT    NOT NULL,
    pid            INTEGER NOT NULL,
    jobs           INTEGER NOT NULL,
    started_at     INTEGER NOT NULL,
    last_heartbeat INTEGER NOT NULL,
    stopped_at     INTEGER
);
