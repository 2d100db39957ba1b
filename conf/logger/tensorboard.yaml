# Training metrics to TensorBoard (torchrl TensorboardLogger): RUN/<log_dir>/<exp_name>/events.*
# Needs `pip install tensorboard`; view with `tensorboard --logdir outputs/train`.
backend: tensorboard
exp_name: train
log_dir: tensorboard        # relative to the run folder
