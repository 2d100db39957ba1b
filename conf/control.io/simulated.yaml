# @package control
# The simulated substation (torchdh.deploy.substation): the detailed building on the evaluation's season behind a
# real OPC UA server on loopback, on a simulated clock (a season in minutes). Live by default: no real plant.
io:
  kind: simulated
  city: ${evaluation.city}
  seed: ${evaluation.seed}    # the first evaluation season: the offline evaluation runs the same one
  start_hour: null            # season hour the plant starts at; null: env.warmup_hours - env.history.hours, so the
                              # controller has the 24 past hours when the evaluation's control starts
  heartbeat_timeout_periods: 2   # the PLC returns to its own curve when the heartbeat is this many periods old
  timeout_s: 2.0
  endpoint: null              # null: a free loopback port; python -m torchdh.deploy.substation: opc.tcp://127.0.0.1:4840/torchdh/
                              # (an address beyond loopback is served with a warning: the simulated PLC has no security)
  seconds_per_period: 3600    # python -m torchdh.deploy.substation only: wall-clock seconds per simulated hour
  faults: []                  # [{kind: dropout|bad|nan|stale|spike|stuck|server_down, signals: [..], start: H, hours: N, value: X}]
mode: live
site_dir: ${hydra:runtime.output_dir}   # a fresh store per simulated run (control.store=sqlite)
