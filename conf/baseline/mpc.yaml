# Model-predictive control (torchdh.baselines.mpc): every hour, plan the supply temperature of the next `horizon`
# hours to maximise the env's reward over them (comfort; minus the bill with reward=comfort_cost), within the
# supply range and the ramp limit; apply the first hour; replan. Needs a forecast: compose forecast=perfect|low|medium|high.
# Compose as
#   - baseline@baselines.mpc: mpc
_target_: torchdh.baselines.MPC
name: mpc
model: surrogate            # the planning model: surrogate (the LSTM: what a site can run) | physics (the detailed building)
weather: forecast           # forecast: the observation's forecast (conf/forecast) | truth: the season's weather (oracle)
horizon: 24                 # h planned at every hour (BOPTEST's default forecast length); needs forecast.horizon >= horizon - 1
replan_every: 1             # h between plans, 1..horizon; between them the plan's next hours are applied (held to the ramp);
                            # apply only a plan's start (horizon >= 2 x replan_every): its last hours are free to fall
terminal_hours: 0           # h the plan's last supply is held past the horizon in the model, those hours scored too
                            # (a terminal value for the heat left in the rooms and pipes); 0: none
solver: gradient            # gradient: projected Adam on the plan | mppi: sampling (model-predictive path integral)
max_ramp: ${substation.max_ramp}  # K/h between consecutive hours (the substation's limit)
bias_correction: true       # add the last hour's measured - predicted indoor and return temperatures over the horizon
gradient:
  iterations: 20            # Adam steps per plan (warm-started from the previous plan shifted by one hour)
  lr: 0.3                   # K per step (Adam's step size): no sourced value, tuned on training-city seasons
mppi:
  samples: 64               # plans per season and round (the mean among them)
  iterations: 3             # rounds per plan
  noise: 1.0                # K, std of the per-hour perturbation
  temperature: 1.0          # reward units (K h): softmax temperature of the weights
  seed: 0
