# DQN hyperparameters (paper, appendix "DQN hyperparameters"), shared by agent=incremental and
# agent=residual (their defaults list it); a base, not an option: its name starts with "_".
name: dqn
_target_: torchdh.agents.dqn.DQNAgent  # the agent class the trainer builds (torchdh.agents.interface.Agent)
algorithm: dqn              # its name in tables and figures: dqn (this file) | ddpg | td3 (continuous actions)
action_space: discrete      # the action is a one-hot over env.action_offsets
action_mode: incremental    # incremental (Agent 1: Ts = Ts_prev + a) | residual (Agent 2: Ts = Tb(To) + a)
observe_forecast: false     # true: the forecast's summary joins every History frame (env.forecast_observation; needs forecast=...)
lr: 1.0e-3                  # Adam learning rate (paper)
buffer_size: 1000000        # replay capacity, transitions (paper); capped at the run's frames
batch_size: 32              # transitions per gradient update (paper)
gamma: 0.9                  # discount (paper: ~30 h horizon)
target_update_interval: 200 # gradient updates between hard copies to the target network (paper)
learning_starts: 1000       # frames collected before the first update (stable-baselines' default;
                            # the paper's hyperparameter names are stable-baselines DQN's)
loss_function: smooth_l1    # Huber (stable-baselines DQN, whose parameter names the paper uses) | l2 | l1
double_dqn: false
grad_clip: 10.0              # max gradient norm (stable-baselines default), null = none
exploration:                # epsilon-greedy: eps_init -> eps_end, linear over `fraction` of the frames
  eps_init: 1.0
  eps_end: 0.1
  fraction: 0.8
network:
  num_cells: [64, 64]       # two hidden layers of 64 (paper)
  activation: relu
loss_impl: lean             # lean: DQNLoss's loss on the sample's tensors (fast) | torchrl: DQNLoss.forward
