# The true weather of the next `horizon` hours (torchdh.envs.forecast.Forecast without error).
name: perfect
horizon: 24               # h (BOPTEST's default)
seed: 0
error: {}
