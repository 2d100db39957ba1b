# One price and one carbon factor per carrier (torchdh.plant.Tariff); sources: control-levers.md, section 2.
kind: flat
currency: CNY
price:                      # per kWh of the carrier
  heat: 0.16                # Beijing metered residential heat, 44.45 CNY/GJ (beijing.gov.cn, 2020)
  electricity: 0.4883       # Beijing residential first tier (2012)
  gas: 0.24                 # per kWh_LHV: 2.05-2.4 CNY/m3 at 9.3 kWh_LHV/m3 (derived; current tiers not found)
carbon:                     # kg CO2 per kWh of the carrier
  heat: 0.44                # coal heat at an ASSUMED boiler efficiency of 0.77 (0.341 kg/kWh coal; unsourced efficiency)
  electricity: 0.5568       # China grid average 2021 (MEE/NBS)
  gas: 0.202                # natural gas, IPCC 2006 default (LHV basis)
