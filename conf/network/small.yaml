# A small network for tests: a plant, one junction, three substations on short pipes, given
# inline. Units: m (lengths, coordinates, inner diameters), W/(m K) (U of one pipe), degrees.
# A pipe's dn: <DN> takes the inner diameter and U-value of that EN 253 series-1 size
# (torchdh.district.layout.PIPE_SERIES); diameter / u_value given beside it win.
_target_: torchdh.district.DistrictNetwork
layout:
  source: inline
  name: small
  plant: plant
  substation:                 # defaults of every substation (a node's own substation: {...} wins)
    building: multi_apartment # conf/building/<name>.yaml
    scale: 1.0                # copies of that building (-)
    emitter: radiator         # radiator | floor
  nodes:                      # x, y: m, for drawing
    - {name: plant, x: 0.0, y: 0.0}
    - {name: J1, x: 60.0, y: 0.0}
    - {name: S1, x: 60.0, y: 25.0, substation: true}
    - {name: S2, x: 100.0, y: 0.0, substation: {scale: 1.5, envelope: 1.3}}
    - {name: S3, x: 60.0, y: -30.0, substation: {emitter: floor, orientation: 90.0}}
  pipes:                      # length: m trench; diameter: m inner; u_value: W/(m K) per pipe
    - {from: plant, to: J1, length: 60.0, dn: 65}
    - {from: J1, to: S1, length: 25.0, dn: 32}
    - {from: J1, to: S2, length: 40.0, diameter: 0.0419, u_value: 0.20}
    - {from: J1, to: S3, length: 30.0, dn: 32}
# (model settings: the lead adds below)
