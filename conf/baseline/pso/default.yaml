# The batched particle swarm both baselines are tuned with (torchdh.baselines.particle_swarm);
# each baseline sets its own seed.
n_particles: 16
n_iterations: 20
inertia: 0.72
cognitive: 1.49
social: 1.49
max_velocity: 0.5           # fraction of the box width per iteration
