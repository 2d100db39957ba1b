"""Small configurations shared by the tests (Hydra override lists).

The suite must stay fast: short seasons and a tiny surrogate fitted on a tiny dataset. The
tiny surrogate's quality does not matter where it is used, only the plumbing; the real
accuracy is measured by `python fit_surrogate.py` (README).
"""

#: A surrogate fitted in seconds on 6 simulated seasons (cached once per test session).
TINY_SURROGATE = [
    "dataset.n_series=6",
    "dataset.chunk_size=6",
    "surrogate.fit.max_epochs=1",
    "surrogate.fit.steps_per_epoch=5",
    "surrogate.fit.seq_len=160",
    "surrogate.fit.batch_size=8",
    "surrogate.fit.val_windows=32",
    "surrogate.eval.holdout.seasons=1",  # the unseen-city score on one season (its plumbing, not its value)
]

#: Short seasons under a fixed warm-up curve (no PSO fit): for envs built directly in a test.
TINY_SEASONS = ["weather.n_hours=240", "env.control_hours=48", "env.water_curve=[38.0,-0.6]", *TINY_SURROGATE]

#: Short seasons and small swarms for whole evaluation / training runs (evaluate.py, train.py).
TINY_RUN = [
    "weather.n_hours=240",
    "env.control_hours=48",
    "env.seasons.seeds_per_city=1",
    "baselines.water_curve.seasons.cities=[Beijing,Harbin]",
    "baselines.water_curve.pso.n_particles=4",
    "baselines.water_curve.pso.n_iterations=2",
    "baselines.pid.seasons.cities=[Beijing,Harbin]",
    "baselines.pid.pso.n_particles=4",
    "baselines.pid.pso.n_iterations=2",
    *TINY_SURROGATE,
    "progress=false",
    "evaluation.num_seasons=5",  # the tables' 20 make the frontier batch 180 rows: the suite stays < 10 min
]

#: The metrics of every (policy, backend) entry of results.json.
METRICS = {
    "mae", "std", "energy_kwh", "energy_gain_pct", "co2_saved_g_m2", "discomfort_kh",
    "mean_error", "median_error", "floor_hours", "ceiling_hours", "supply_change", "ramp_hours",
    "final_energy_kwh", "cost", "co2_kg", "loss_kwh",  # the plant and tariff (conf/plant, conf/tariff)
    # read off the water curve's frontier (evaluation.frontier)
    "saving_equal_comfort_pct", "saving_equal_comfort_energy_pct", "saving_equal_comfort_final_energy_pct",
    "saving_equal_comfort_cost_pct", "saving_equal_comfort_co2_pct",
    "saving_equal_discomfort_pct", "saving_equal_discomfort_energy_pct", "saving_equal_discomfort_final_energy_pct",
    "saving_equal_discomfort_cost_pct", "saving_equal_discomfort_co2_pct",
}  # fmt: skip

#: A 2-round training on the physics backend under a fixed warm-up curve: no surrogate, no PSO (seconds).
TINY_PHYSICS_TRAIN = [
    "train.model=physics",
    "env.water_curve=[40.0,-1.0]",
    "env.control_hours=30",
    "env.warmup_hours=30",
    "train.num_envs=3",
    "train.episodes=6",
    "agent.learning_starts=20",
    "progress=false",
]
