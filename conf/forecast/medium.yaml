# BOPTEST's "medium" forecast uncertainty (source as in low.yaml). Outdoor temperature error sd 1.20 / 1.47 / 1.62 K
# at lead 0 / 6 / 24 h, mean +0.03 K at 24 h (derived).
defaults:
  - low
  - _self_
name: medium
error:
  outdoor_temp: {F0: 0.15, K0: 1.2, F: 0.93, K: 0.6, mu: 0.0}
  ghi: {ag0: 15.02, bg0: 122.6, phi: 0.63, ag: 4.44, bg: 91.97}
