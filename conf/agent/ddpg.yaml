# DDPG (the paper's suggestion for continuous control; TorchRL's DDPGLoss, torchdh.agents.actor_critic):
# the action is the supply temperature's offset a in K, any value in the action grid's range
# [min, max] of env.action_offsets ([-3, 3] K), the same loop, replay and evaluation as the DQNs.
# Values without a source are common DDPG/TD3 defaults (Fujimoto et al. 2018), not tuned here.
name: ddpg
_target_: torchdh.agents.actor_critic.ActorCriticAgent
algorithm: ddpg             # ddpg | td3: the loss (DDPGLoss, TD3Loss)
action_space: continuous
action_mode: residual       # residual (Ts = Tb(To) + a, like Agent 2) | incremental (Ts = Ts_prev + a, like Agent 1)
observe_forecast: false     # true: the forecast's summary joins every History frame (needs forecast=...)
actor_lr: 1.0e-4            # Adam, the actor
critic_lr: 1.0e-3           # Adam, the critic(s)
buffer_size: 1000000        # replay capacity, transitions (as the DQNs); capped at the run's frames
batch_size: 64              # transitions per gradient update
gamma: 0.9                  # discount (as the DQNs, paper: ~30 h horizon)
tau: 0.005                  # Polyak rate of the target networks, after every actor update
learning_starts: 1000       # frames collected before the first update
loss_function: l2           # the critic's TD loss: l2 | l1 | smooth_l1
policy_delay: 1             # critic updates per actor update (DDPG: 1)
grad_clip: 10.0             # max gradient norm of each network, null = none
exploration:                # Gaussian noise on the offset: sigma_init -> sigma_end K, linear over `fraction` of the frames
  sigma_init: 1.0
  sigma_end: 0.1
  fraction: 0.8
loss_impl: lean             # lean: the TorchRL loss's losses on the sample's tensors (fast) | torchrl: its own methods
network:                    # actor and critic alike (the DQNs' size)
  num_cells: [64, 64]
  activation: relu
