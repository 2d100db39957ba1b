# BOPTEST's "low" forecast uncertainty (Zheng et al. 2025, doi:10.1080/19401493.2025.2453537; ibpsa/project1-boptest
# forecast/forecast_uncertainty_params.json; ../shared/notes/control-levers.md section 4). Error sd of the outdoor
# temperature 0.60 / 0.89 / 1.01 K at lead 0 / 6 / 24 h (derived).
name: low
horizon: 24               # h, <= 48 with an error model (the calibration's horizon)
seed: 0                   # mixed into each season's key: another seed, other errors
error:
  outdoor_temp: {F0: 0.0, K0: 0.6, F: 0.92, K: 0.4, mu: 0.0}       # K
  ghi: {ag0: 4.44, bg0: 57.42, phi: 0.62, ag: 1.86, bg: 45.64}     # W/m2
