# BOPTEST's "high" forecast uncertainty (source as in low.yaml). Outdoor temperature error sd 1.50 / 1.88 / 2.19 K
# at lead 0 / 6 / 24 h, mean -0.38 K at 24 h (derived).
defaults:
  - low
  - _self_
name: high
error:
  outdoor_temp: {F0: -0.58, K0: 1.5, F: 0.95, K: 0.7, mu: -0.015}
  ghi: {ag0: 32.09, bg0: 119.94, phi: 0.67, ag: 10.63, bg: 87.44}
