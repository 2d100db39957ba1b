# The operators' design curve: the straight line Ts(To) through the network's design point (its design supply
# temperature at its design outdoor temperature) and a mild-weather point at the end of the heating season; what
# heat stations actually run. Fitted on nothing. Compose as
#   - baseline@baselines.design_curve: design_curve      (env=network: conf/network's design point)
_target_: torchdh.baselines.DesignCurve
name: design_curve
design_point: ["${network.design.outdoor_temp}", "${network.design.supply_temp}"]   # [To C, Ts C]
mild_point: [15.0, 40.0]    # [To C, Ts C]: about 40 C at the end of the season (../shared/notes/network.md, 6)
