# Training metrics to Weights & Biases (torchrl WandbLogger). Needs `pip install wandb` and
# `wandb login` (or offline: true, then `wandb sync RUN/wandb/...`). resume=true continues the same W&B run.
backend: wandb
exp_name: ${agent.name}-${reward.name}-${env.name}-seed${seed}
project: torchdh
offline: false
log_dir: wandb              # relative to the run folder (W&B's local files)
