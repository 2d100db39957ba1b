# The SLURM launcher's settings run on this machine by submitit's local executor
# (to try a sweep before a cluster): python train.py -m hydra/launcher=slurm_local ...
defaults:
  - submitit_local
  - _self_
timeout_min: 60
cpus_per_task: 1
tasks_per_node: 1
nodes: 1
mem_gb: 4
