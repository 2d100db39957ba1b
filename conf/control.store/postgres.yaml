# PostgreSQL / TimescaleDB decision store (torchdh.deploy.store.PostgresStore, pip install -e ".[deploy]").
# The URL (with its password) comes from this environment variable, never from the YAML:
#   export TORCHDH_STORE_URL=postgresql://torchdh@db.local/torchdh
kind: postgres
url_env: TORCHDH_STORE_URL
period_seconds: ${control.period_seconds}   # the store refuses a file kept with another period
lease_seconds: null         # s a controller's lease stays fresh after its last write (null: two periods);
                            # a second controller is refused while it is fresh (torchdh.deploy.store)
