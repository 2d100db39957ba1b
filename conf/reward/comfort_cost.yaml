# r = -sum_j |Tin_j - 18 C| - cost_weight x the hour's bill (torchdh.envs.transforms.CostTerm), the bill under the
# composed plant and tariff (price by clock hour). Sweep the weight: python train.py -m reward=comfort_cost reward.cost_weight=0.5,1,2
defaults:
  - constant
  - _self_
name: comfort_cost
cost_weight: 1.0            # reward units (K summed over the rooms, per hour) per currency unit (or kg CO2) of the bill;
                            # 1.0 puts a heat pump's hourly bill (about 1-3 CNY at 0.3-0.5 CNY/kWh) on the scale of
                            # the comfort term (about 5 K at 0.5 K per room): a starting point, not a sourced value
cost: cost                  # cost (the tariff's price) | co2 (its carbon factor, kg/kWh)
terms:                      # the comfort term (constant.yaml), then the bill's
  cost:
    _target_: torchdh.envs.factory.cost_term
    weight: ${reward.cost_weight}
    priced: ${reward.cost}
    plant: ${plant}
    tariff: ${tariff}
