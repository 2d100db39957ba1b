# SQLite decision store (torchdh.deploy.store.SQLiteStore): WAL, one transaction per decision, schema-versioned.
# Keep one file per site across restarts: the controller resumes from it (history, heartbeat, no decision twice).
kind: sqlite
path: outputs/control/${control.site.name}/decisions.sqlite
period_seconds: ${control.period_seconds}   # the store refuses a file kept with another period
