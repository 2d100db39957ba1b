# A condensing gas boiler (torchdh.plant.GasBoiler): efficiency on the gas's higher heating value by return
# temperature, Lochinvar Crest FBdash2501 at 50 % firing (lbl-srg/modelica-buildings Buildings/Fluid/Boilers/Data);
# the knee sits at the flue-gas dew point, 55-59 C (control-levers.md, section 1.3).
name: gas_boiler
source:
  kind: gas_boiler
  return_temp: [21.0, 26.6, 32.2, 37.8, 43.3, 48.9, 54.5, 60.0, 65.6, 71.1]
  efficiency: [0.988, 0.981, 0.969, 0.952, 0.932, 0.907, 0.891, 0.883, 0.878, 0.877]
  hhv_per_lhv: 1.11          # natural gas (control-levers.md 1.3): the bill counts gas on the LHV, as the tariff prices it
pipe: null
