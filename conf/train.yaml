# python train.py: train an agent (DQN Agent 1 / 2, DDPG, TD3) on the surrogate, then evaluate it with the baselines on
# the test city (surrogate and detailed building) -> results.json, results.md, figures.
#   python train.py agent=incremental|residual reward=constant|two_level seed=N hydra.run.dir=DIR
#   python train.py -m agent=incremental,residual seed=0,1,2        (joblib, in parallel here)
#   python train.py -m experiment=table1                             (a sweep declared in conf/experiment/)
#   python train.py -m hydra/launcher=slurm agent=... seed=...      (SLURM via submitit)
# Everything evaluate.py composes (env, reward, building, weather, surrogate, dataset,
# paths, baselines, evaluation) comes from conf/evaluate.yaml.
defaults:
  - evaluate
  - agent: incremental
  - logger: csv
  - optional train.weather: null  # the training pool's weather when not the fit/test weather: coupled | synthetic
  - _self_
  - optional experiment: null  # a named sweep, conf/experiment/<name>.yaml: python train.py -m experiment=table1
  - override hydra/launcher: local

seed: 0                     # seeds the network, the exploration, the replay and the season draws
device: cpu                 # where training runs (env, surrogate, collector, replay, loss): cpu | cuda | cuda:N | mps;
                            # the evaluation runs on the CPU (the detailed building is CPU-only)
resume: false               # continue an interrupted run from DIR/checkpoint.pt
train:
  model: surrogate          # the model the agent learns in: surrogate (paper: the LSTM) | physics (the building)
  episodes: 300             # training seasons (paper); rounded up to whole rounds of num_envs
  num_envs: 20              # B seasons stepping together (300 episodes = 15 rounds of 20), per seed
  seeds: null               # [0,1,2]: these seeds train together in one process (vectorised, K x B envs,
                            # one stacked update); each gets RUN/seed<k>/. null: the one `seed`
  steps_per_batch: 1        # collector batch = num_envs x steps_per_batch frames
  updates_per_frame: 1      # gradient updates per collected frame (paper: 1)
  checkpoint_every_rounds: 1  # a checkpoint at every round end (num_envs x control_hours frames)
  num_threads: 1
  compile: false            # true: torch.compile (inductor) of the stacked update's gradients and clipping,
                            # ~1.5x faster updates here after ~10 s of compiling; float rounding differs
evaluation:
  models: ${oc.select:env.evaluation_models,both}  # both: the surrogate and the detailed building (evaluate.py:
                            # physics); an env without a surrogate says physics (env=network)
evaluate: true              # evaluate the agent and the baselines at the end of training

hydra:
  run:
    dir: outputs/train/${agent.name}-${reward.name}-${env.name}-${seed_tag:${seed},${train.seeds}}/${now:%Y-%m-%d_%H-%M-%S}
  sweep:
    dir: outputs/sweeps/${now:%Y-%m-%d_%H-%M-%S}
    subdir: ${agent.name}-${reward.name}-${env.name}-${seed_tag:${seed},${train.seeds}}
