# Training metrics (one value per round, x = frames) through torchrl.record.loggers.CSVLogger:
# RUN/<log_dir>/<exp_name>/scalars/train/<metric>.csv, rows "frames,value". Needs nothing extra.
# (RUN/train_log.csv, one row per episode, is written whatever the logger.)
backend: csv
exp_name: train
log_dir: logs               # relative to the run folder
