# Replay a measured substation file (docs/measured-data.md) through the controller (torchdh.deploy.replay).
kind: csv
path: ???                     # the CSV; control.hours=null would run it all (set it to the file's hours)
