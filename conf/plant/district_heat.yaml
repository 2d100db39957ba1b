# Heat bought at the substation (the paper's case): one kWh of heat is one kWh bought (torchdh.plant.BoughtHeat).
name: district_heat
source:
  kind: district_heat
pipe: null                  # no distribution network before the substation
