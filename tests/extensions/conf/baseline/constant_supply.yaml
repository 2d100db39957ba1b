# The best constant supply temperature on the training cities' first season (tests/extensions/constant_supply.py).
_target_: constant_supply.ConstantSupply
name: constant_supply
model: physics              # the model it is fitted on
low: 25.0                   # C, the grid's first value
high: 45.0                  # C, its last
step: 1.0                   # K between grid values
seasons:
  cities: train
  seeds: ["${env.seasons.seed_start}"]
