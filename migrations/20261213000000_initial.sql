-- The initial schema. Forward-only: never edit a migration after it has landed; add a new one.
-- Times are RFC 3339 UTC text except lease deadlines, which are Unix milliseconds so that
-- comparisons in SQL are plain integer comparisons.

CREATE TABLE fleets (
    id          INTEGER PRIMARY KEY,
    name        TEXT NOT NULL UNIQUE,
    created_at  TEXT NOT NULL
);

-- Only a SHA-256 of the secret is stored; the secret is shown once.
CREATE TABLE tokens (
    id          TEXT PRIMARY KEY,
    fleet_id    INTEGER NOT NULL REFERENCES fleets(id),
    role        TEXT NOT NULL CHECK (role IN ('read', 'write', 'admin')),
    label       TEXT NOT NULL DEFAULT '',
    hash        BLOB NOT NULL UNIQUE,
    created_at  TEXT NOT NULL,
    revoked_at  TEXT
);

CREATE TABLE vehicles (
    id          INTEGER PRIMARY KEY,
    fleet_id    INTEGER NOT NULL REFERENCES fleets(id),
    name        TEXT NOT NULL,
    config_json TEXT NOT NULL DEFAULT '{}',
    created_at  TEXT NOT NULL,
    UNIQUE (fleet_id, name)
);

-- Content-addressed blobs, shared by every log with the same bytes (in any fleet). A row is
-- written only after the object is renamed into place, so a row always means a whole file.
CREATE TABLE blobs (
    sha256      TEXT PRIMARY KEY,
    bytes       INTEGER NOT NULL,
    created_at  TEXT NOT NULL
);

CREATE TABLE logs (
    id            TEXT PRIMARY KEY,
    fleet_id      INTEGER NOT NULL REFERENCES fleets(id),
    vehicle_id    INTEGER NOT NULL REFERENCES vehicles(id),
    sha256        TEXT NOT NULL REFERENCES blobs(sha256),
    file_name     TEXT NOT NULL,
    format        TEXT NOT NULL,
    bytes         INTEGER NOT NULL,
    uploaded_at   TEXT NOT NULL,
    start_s       REAL NOT NULL,
    end_s         REAL NOT NULL,
    channel_count INTEGER NOT NULL,
    warnings_json TEXT NOT NULL DEFAULT '[]',
    metadata_json TEXT NOT NULL DEFAULT '{}',
    UNIQUE (fleet_id, sha256)
);
CREATE INDEX logs_by_vehicle ON logs (fleet_id, vehicle_id, uploaded_at);

-- The durable job queue. `log_id` is provenance, not a foreign key: a model keeps naming the
-- log it came from even after the log is deleted.
CREATE TABLE jobs (
    id               TEXT PRIMARY KEY,
    seq              INTEGER NOT NULL UNIQUE,
    fleet_id         INTEGER NOT NULL REFERENCES fleets(id),
    vehicle_id       INTEGER NOT NULL REFERENCES vehicles(id),
    log_id           TEXT NOT NULL,
    name             TEXT NOT NULL,
    estimator        TEXT NOT NULL,
    request_json     TEXT NOT NULL,
    state            TEXT NOT NULL CHECK (state IN ('queued', 'running', 'succeeded', 'failed', 'cancelled')),
    attempts         INTEGER NOT NULL DEFAULT 0,
    max_attempts     INTEGER NOT NULL,
    lease_owner      TEXT,
    lease_expires_ms INTEGER,
    cancel_requested INTEGER NOT NULL DEFAULT 0,
    progress         REAL NOT NULL DEFAULT 0,
    stage            TEXT NOT NULL DEFAULT '',
    error            TEXT NOT NULL DEFAULT '',
    history_json     TEXT NOT NULL DEFAULT '[]',
    model_id         TEXT,
    created_at       TEXT NOT NULL,
    updated_at       TEXT NOT NULL
);
CREATE INDEX jobs_claimable ON jobs (state, lease_expires_ms, seq);
CREATE INDEX jobs_by_fleet ON jobs (fleet_id, seq);

-- One model per job (UNIQUE job_id) and one number per version (UNIQUE vehicle, name,
-- version): a job that runs twice can never write two models.
CREATE TABLE models (
    id                TEXT PRIMARY KEY,
    fleet_id          INTEGER NOT NULL REFERENCES fleets(id),
    vehicle_id        INTEGER NOT NULL REFERENCES vehicles(id),
    name              TEXT NOT NULL,
    version           INTEGER NOT NULL,
    job_id            TEXT NOT NULL UNIQUE REFERENCES jobs(id),
    log_id            TEXT NOT NULL,
    estimator         TEXT NOT NULL,
    estimator_version INTEGER NOT NULL,
    params_json       TEXT NOT NULL,
    window_json       TEXT NOT NULL,
    validation_json   TEXT NOT NULL,
    report_json       TEXT NOT NULL,
    created_at        TEXT NOT NULL,
    UNIQUE (vehicle_id, name, version)
);
CREATE INDEX models_by_fleet ON models (fleet_id, name, vehicle_id, version);

CREATE TABLE model_parameters (
    model_id  TEXT NOT NULL REFERENCES models(id),
    ord       INTEGER NOT NULL,
    name      TEXT NOT NULL,
    value     REAL NOT NULL,
    std       REAL,
    PRIMARY KEY (model_id, name)
);

CREATE TABLE model_metrics (
    model_id  TEXT NOT NULL REFERENCES models(id),
    segment   TEXT NOT NULL CHECK (segment IN ('estimation', 'validation')),
    key       TEXT NOT NULL,
    value     REAL NOT NULL,
    PRIMARY KEY (model_id, segment, key)
);

-- A parameter of a new version that moved beyond the combined uncertainty of the previous one.
CREATE TABLE drift (
    model_id          TEXT NOT NULL REFERENCES models(id),
    parameter         TEXT NOT NULL,
    previous_model_id TEXT NOT NULL REFERENCES models(id),
    previous          REAL NOT NULL,
    current           REAL NOT NULL,
    sigmas            REAL NOT NULL,
    PRIMARY KEY (model_id, parameter)
);
