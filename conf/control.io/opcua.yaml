# A substation's PLC over OPC UA (torchdh.deploy.opcua.OpcUaIO). Security and credentials come from the
# environment, never from here: TORCHDH_OPCUA_SECURITY ("Basic256Sha256,SignAndEncrypt,cert.der,key.pem"),
# TORCHDH_OPCUA_USER, TORCHDH_OPCUA_PASSWORD.
kind: opcua
endpoint: opc.tcp://127.0.0.1:4840/torchdh/   # python -m torchdh.deploy.substation serves the simulated substation here
timeout_s: 2.0                # bound on each request and reconnect
nodes_file: null              # a YAML file mapping signal -> NodeId for a real site (replaces `nodes`)
# signal -> NodeId ("ns=2;s=..." or "nsu=<namespace uri>;s=..."): the simulated substation's layout. One
# indoor_temp_<room> per room of the policy's building, in its room order; the commands last.
nodes:
    outdoor_temp: "nsu=urn:torchdh:substation;s=Substation.outdoor_temp"
    ghi: "nsu=urn:torchdh:substation;s=Substation.ghi"
    supply_temp: "nsu=urn:torchdh:substation;s=Substation.supply_temp"
    return_temp: "nsu=urn:torchdh:substation;s=Substation.return_temp"
    mass_flow: "nsu=urn:torchdh:substation;s=Substation.mass_flow"
    indoor_temp_1S: "nsu=urn:torchdh:substation;s=Substation.indoor_temp_1S"
    indoor_temp_1W: "nsu=urn:torchdh:substation;s=Substation.indoor_temp_1W"
    indoor_temp_2E: "nsu=urn:torchdh:substation;s=Substation.indoor_temp_2E"
    indoor_temp_3E: "nsu=urn:torchdh:substation;s=Substation.indoor_temp_3E"
    indoor_temp_3W: "nsu=urn:torchdh:substation;s=Substation.indoor_temp_3W"
    indoor_temp_4W: "nsu=urn:torchdh:substation;s=Substation.indoor_temp_4W"
    indoor_temp_5E: "nsu=urn:torchdh:substation;s=Substation.indoor_temp_5E"
    indoor_temp_5S: "nsu=urn:torchdh:substation;s=Substation.indoor_temp_5S"
    indoor_temp_6E: "nsu=urn:torchdh:substation;s=Substation.indoor_temp_6E"
    indoor_temp_6S: "nsu=urn:torchdh:substation;s=Substation.indoor_temp_6S"
    indoor_temp_6W: "nsu=urn:torchdh:substation;s=Substation.indoor_temp_6W"
    supply_temp_setpoint: "nsu=urn:torchdh:substation;s=Substation.supply_temp_setpoint"
    heartbeat: "nsu=urn:torchdh:substation;s=Substation.heartbeat"
