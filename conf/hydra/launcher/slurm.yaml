# SLURM cluster launcher (hydra-submitit-launcher):
#   python train.py -m hydra/launcher=slurm hydra.launcher.partition=cpu agent=incremental,residual seed=0,1,2
# One job per run, one CPU core each (the training loop runs single-threaded).
defaults:
  - submitit_slurm
  - _self_
timeout_min: 60
cpus_per_task: 1
tasks_per_node: 1
nodes: 1
mem_gb: 4
partition: null
array_parallelism: 64
setup: null                 # e.g. ["source /path/to/repo/.venv/bin/activate"]
