# An air-source heat pump (torchdh.plant.HeatPump); sources: ../shared/notes/control-levers.md, section 1.1.
name: heat_pump
source:
  kind: heat_pump
  source: air
  carnot_fraction: 0.5      # with the +4/-6 K approaches (openenergymonitor heat pump model; Toshiba HWS-802 data: 0.46-0.53)
  condenser_approach: 4.0   # K above the supply temperature
  evaporator_approach: 6.0  # K below the outdoor temperature
  # COP factor of frosting by outdoor temperature, NTA 8800:2020 App. Q (piecewise linear, 0.75 at +2 C)
  defrost: [[-7.0, 1.0], [2.0, 0.75], [7.0, 1.0]]
  capacity: null            # W (null: unlimited); above it an electric backup heater (backup_cop)
  backup_cop: 1.0
  min_lift: 5.0             # K, keeps the COP finite
pipe: null
