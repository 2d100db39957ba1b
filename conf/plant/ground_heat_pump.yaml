# A ground-source (brine) heat pump: the same model on a fixed source temperature, no frosting.
name: ground_heat_pump
source:
  kind: heat_pump
  source: fixed
  source_temp: 5.0          # C, ground brine (control-levers.md, section 1.2)
  carnot_fraction: 0.55     # brine/water ground source (oemof-thermal docs, VDE study)
  condenser_approach: 4.0
  evaporator_approach: 5.0
  defrost: []
  capacity: null
  backup_cop: 1.0
  min_lift: 5.0
pipe: null
