# TD3 (TorchRL's TD3Loss): DDPG with two critics (the smaller target), target policy smoothing and
# a delayed actor (Fujimoto et al. 2018, "Addressing function approximation error in actor-critic
# methods": policy_delay 2, policy noise 0.2 clipped at 0.5 of a [-1, 1] action; here in K of the
# [-3, 3] K offset, scaled by 3: 0.6 and 1.5 K).
defaults:
  - ddpg
  - _self_
name: td3
algorithm: td3
loss_function: l2
policy_delay: 2             # critic updates per actor (and target) update
policy_noise: 0.6           # K, std of the target policy's smoothing noise
noise_clip: 1.5             # K, its clip
