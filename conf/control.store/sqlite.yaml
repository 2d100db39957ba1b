# SQLite decision store (torchdh.deploy.store.SQLiteStore): WAL, one transaction per decision, schema-versioned.
# Keep one file per site across restarts: the controller resumes from it (history, heartbeat, no decision twice).
kind: sqlite
path: ${control.site_dir}/decisions.sqlite
period_seconds: ${control.period_seconds}   # the store refuses a file kept with another period
lease_seconds: null         # s a controller's lease stays fresh after its last write (null: two periods);
                            # a second controller is refused while it is fresh (torchdh.deploy.store)
