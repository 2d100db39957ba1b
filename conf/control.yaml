# python control.py: the supervisory controller next to a substation (torchdh.deploy; README, "A real site").
#   python control.py control.io=simulated control.hours=168 hydra.run.dir=DIR   # the simulated substation over OPC UA
#   python control.py control.io.endpoint=opc.tcp://plc:4840 control.io.nodes_file=site-nodes.yaml  # a site, shadow mode
#   python control.py control.io=csv control.io.path=substation.csv                # replay a measured file
# The env, reward, building, weather and baselines are those the policy was trained and evaluated with
# (conf/evaluate.yaml); agent/seed name the train.py run whose agent.pt `control.policy.checkpoint: latest` finds.
defaults:
  - evaluate
  - agent: incremental
  - control: default
  - control.store: sqlite     # sqlite | postgres (the decision store)
  - control.io: opcua         # opcua (a site) | csv (replay a measured file) | simulated (the building over OPC UA)
  - _self_

seed: 0

hydra:
  run:
    dir: outputs/control/${now:%Y-%m-%d_%H-%M-%S}
