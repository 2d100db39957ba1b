"""OPC UA link over real TCP loopback: a SubstationServer and an OpcUaIO client, no mocks."""

from __future__ import annotations

import asyncio
import logging
import math
import statistics
import time
from datetime import UTC, datetime, timedelta

import pytest

from torchdh.deploy.opcua import IOUnavailable, LoopThread, OpcUaIO, SubstationServer, free_port
from torchdh.deploy.signals import HEARTBEAT, SETPOINT, measurement_signals

ROOMS = [f"r{i:02d}" for i in range(11)]
SIGNALS = measurement_signals(ROOMS)  # 5 scalars + 11 rooms = 16 measurements
#: s per OPC UA request: 1 s timed out a loopback connect on a 2-core machine running the suite beside two
#: evaluations (2026-12-25); the fail-fast bounds below are multiples of it
TIMEOUT_S = 3.0


def _endpoint() -> str:
    return f"opc.tcp://127.0.0.1:{free_port()}/torchdh/"


@pytest.fixture(autouse=True)
def _no_security_env(monkeypatch: pytest.MonkeyPatch) -> None:
    for name in ("TORCHDH_OPCUA_SECURITY", "TORCHDH_OPCUA_USER", "TORCHDH_OPCUA_PASSWORD"):
        monkeypatch.delenv(name, raising=False)


@pytest.fixture(scope="module")
def server() -> SubstationServer:
    srv = SubstationServer(_endpoint(), SIGNALS)
    srv.start()
    yield srv
    srv.stop()


def _client(server: SubstationServer, **kwargs: object) -> OpcUaIO:
    return OpcUaIO(server.endpoint, server.node_ids(), timeout_s=TIMEOUT_S, **kwargs)


def test_node_layout(server: SubstationServer) -> None:
    ids = server.node_ids()
    assert list(ids) == [*SIGNALS, SETPOINT, HEARTBEAT]
    assert ids["outdoor_temp"].endswith(";s=Substation.outdoor_temp") and ids["outdoor_temp"].startswith("ns=")


def test_read_values_statuses_and_timestamps(server: SubstationServer) -> None:
    now = datetime.now(UTC).replace(microsecond=0)
    old = now - timedelta(hours=5)
    values = {s: 20.0 + i for i, s in enumerate(SIGNALS)}
    values["ghi"] = None
    values["mass_flow"] = math.nan
    server.publish(values, now, status={"ghi": "BadSensorFailure"}, source_times={"return_temp": old})
    with _client(server) as io:
        got = io.read(SIGNALS)
    assert list(got) == SIGNALS
    outdoor = got["outdoor_temp"]
    assert outdoor.value == 20.0 and outdoor.good and outdoor.status == "Good" and outdoor.usable
    assert outdoor.source_time == now and outdoor.source_time.tzinfo is not None
    assert got[f"indoor_temp_{ROOMS[-1]}"].value == 20.0 + len(SIGNALS) - 1
    ghi = got["ghi"]
    assert math.isnan(ghi.value) and not ghi.good and ghi.status == "BadSensorFailure" and not ghi.usable
    flow = got["mass_flow"]
    assert math.isnan(flow.value) and flow.good and not flow.usable
    assert got["return_temp"].source_time == old and got["return_temp"].value == values["return_temp"]


def test_unpublished_signal_reads_waiting_for_initial_data() -> None:
    with SubstationServer(_endpoint(), ["outdoor_temp", "supply_temp"], initial={"supply_temp": 71.5}) as srv:
        with _client(srv) as io:
            got = io.read(["outdoor_temp", "supply_temp"])
        assert not got["outdoor_temp"].good and got["outdoor_temp"].status == "BadWaitingForInitialData"
        assert got["supply_temp"].value == 71.5 and got["supply_temp"].good
        assert srv.command(SETPOINT) == (None, None)


def test_write_commands_reach_the_server_with_their_types(server: SubstationServer) -> None:
    before = datetime.now(UTC)
    with _client(server) as io:
        io.write({SETPOINT: 52.5, HEARTBEAT: 7})
        setpoint, setpoint_time = server.command(SETPOINT)
        heartbeat, _ = server.command(HEARTBEAT)
        assert setpoint == 52.5 and isinstance(setpoint, float)
        assert heartbeat == 7 and isinstance(heartbeat, int)
        assert setpoint_time is not None and before - timedelta(seconds=1) <= setpoint_time <= datetime.now(UTC)
        io.write({HEARTBEAT: 2**32 + 3})  # the counter wraps like a UInt32
        assert server.command(HEARTBEAT)[0] == 3
        with pytest.raises(ValueError, match="non-finite"):
            io.write({SETPOINT: math.nan})
    # The server enforces the types: a UInt32 sent to the Double setpoint node is refused, naming node and status.
    wrong = {HEARTBEAT: server.node_ids()[SETPOINT]}
    with OpcUaIO(server.endpoint, wrong, timeout_s=TIMEOUT_S) as io:
        with pytest.raises(IOUnavailable, match=r"Substation\.supply_temp_setpoint.*BadTypeMismatch"):
            io.write({HEARTBEAT: 1})
    assert server.command(SETPOINT)[0] == 52.5


def test_a_refused_setpoint_leaves_the_heartbeat_where_it_was(server: SubstationServer) -> None:
    with _client(server) as io:
        io.write({SETPOINT: 40.0, HEARTBEAT: 1})
    # the setpoint mapped to a read-only measurement node: the server refuses it, and the heartbeat of the
    # same write must not advance (a PLC would keep applying the old setpoint as long as it changes)
    refusing = {**server.node_ids(), SETPOINT: server.node_ids()[SIGNALS[0]]}
    with OpcUaIO(server.endpoint, refusing, timeout_s=TIMEOUT_S) as io:
        with pytest.raises(IOUnavailable, match="refused"):
            io.write({SETPOINT: 44.0, HEARTBEAT: 2})
    assert server.command(HEARTBEAT)[0] == 1 and server.command(SETPOINT)[0] == 40.0


def test_measurements_are_read_only_for_clients(server: SubstationServer) -> None:
    with _client(server) as io:
        with pytest.raises(IOUnavailable, match="outdoor_temp.*BadUserAccessDenied"):
            io.write({"outdoor_temp": 1.0})


def test_namespace_uri_nodeids_are_resolved(server: SubstationServer) -> None:
    server.publish({"outdoor_temp": -3.5}, datetime.now(UTC))
    nodes = {"outdoor_temp": "nsu=urn:torchdh:substation;s=Substation.outdoor_temp"}
    with OpcUaIO(server.endpoint, nodes, timeout_s=TIMEOUT_S) as io:
        assert io.read(["outdoor_temp"])["outdoor_temp"].value == -3.5
    missing = {"outdoor_temp": "nsu=urn:elsewhere;s=Substation.outdoor_temp"}
    with pytest.raises(ValueError, match=r"'outdoor_temp'.*urn:elsewhere.*not on the server"):
        OpcUaIO(server.endpoint, missing, timeout_s=TIMEOUT_S).connect()


def test_unknown_node_fails_at_connect_naming_signal_and_node(server: SubstationServer) -> None:
    nodes = dict(server.node_ids())
    ns = nodes["ghi"].split(";")[0]
    nodes["ghi"] = f"{ns};s=Substation.no_such_sensor"
    nodes["supply_temp"] = "i=85"  # the Objects folder: exists, but is not a variable
    io = OpcUaIO(server.endpoint, nodes, timeout_s=TIMEOUT_S)
    with pytest.raises(ValueError) as info:
        io.connect()
    message = str(info.value)
    assert "'ghi'" in message and "Substation.no_such_sensor" in message and "BadNodeIdUnknown" in message
    assert "'supply_temp'" in message and "not a Variable" in message
    assert not io.connected
    io.close()


def test_unmapped_signal_and_bad_nodeid_are_config_errors(server: SubstationServer) -> None:
    with pytest.raises(ValueError, match="cannot parse NodeId"):
        OpcUaIO(server.endpoint, {"ghi": "ns=x;s"})
    with _client(server) as io:
        with pytest.raises(ValueError, match=r"not_a_signal.*no NodeId mapped"):
            io.read(["not_a_signal"])


def test_nothing_listening_raises_io_unavailable_quickly() -> None:
    endpoint = _endpoint()
    io = OpcUaIO(endpoint, {"ghi": "ns=2;s=Substation.ghi"}, timeout_s=TIMEOUT_S)
    start = time.perf_counter()
    with pytest.raises(IOUnavailable, match=endpoint.replace(".", r"\.")):
        io.connect()
    with pytest.raises(IOUnavailable, match="cannot connect"):
        io.read(["ghi"])
    assert time.perf_counter() - start < 2 * TIMEOUT_S
    io.close()


def test_server_restart_reconnect_once(caplog: pytest.LogCaptureFixture) -> None:
    srv = SubstationServer(_endpoint(), SIGNALS)
    srv.start()
    io = _client(srv)
    try:
        t0 = datetime.now(UTC)
        srv.publish({"outdoor_temp": 1.0}, t0)
        io.connect()
        assert io.read(["outdoor_temp"])["outdoor_temp"].value == 1.0

        # Restart mid-run: the next read's first request fails, one reconnect, then it succeeds.
        srv.restart()
        srv.publish({"outdoor_temp": 2.0}, t0)
        caplog.clear()
        with caplog.at_level(logging.INFO):
            assert io.read(["outdoor_temp"])["outdoor_temp"].value == 2.0
        assert any("reconnecting once" in r.getMessage() for r in caplog.records)

        # While the server is down every call fails fast with IOUnavailable; writes too.
        srv.stop()
        caplog.clear()
        with caplog.at_level(logging.WARNING):
            for call in (lambda: io.read(SIGNALS), lambda: io.write({HEARTBEAT: 1}), lambda: io.read(SIGNALS)):
                start = time.perf_counter()
                with pytest.raises(IOUnavailable, match="cannot connect"):
                    call()
                assert time.perf_counter() - start < TIMEOUT_S
        noisy = [r for r in caplog.records if r.name.startswith("asyncua") and r.levelno >= logging.WARNING]
        assert noisy == [], [r.getMessage() for r in noisy]

        # Back up: the next call reconnects (one attempt) and works, commands included.
        srv.start()
        srv.publish({"outdoor_temp": 3.0}, t0)
        assert io.read(["outdoor_temp"])["outdoor_temp"].value == 3.0
        io.write({SETPOINT: 45.0, HEARTBEAT: 9})
        assert srv.command(SETPOINT)[0] == 45.0 and srv.command(HEARTBEAT)[0] == 9
    finally:
        io.close()
        srv.stop()


def test_round_trip_latency_16_reads_2_writes(server: SubstationServer) -> None:
    server.publish({s: 1.0 for s in SIGNALS}, datetime.now(UTC))
    with _client(server) as io:
        io.read(SIGNALS)  # warm up
        durations = []
        for beat in range(50):
            start = time.perf_counter()
            readings = io.read(SIGNALS)
            io.write({SETPOINT: 40.0 + beat * 0.1, HEARTBEAT: beat})
            durations.append(time.perf_counter() - start)
            assert len(readings) == 16
    median_ms = statistics.median(durations) * 1e3
    print(
        f"OPC UA loopback: read of 16 + write of 2, median {median_ms:.2f} ms over 50 (max {max(durations) * 1e3:.1f})"
    )
    assert median_ms < 200.0


def test_security_comes_from_the_environment(server: SubstationServer, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("TORCHDH_OPCUA_SECURITY", "Basic256Sha256")
    with pytest.raises(ValueError, match="TORCHDH_OPCUA_SECURITY is not a usable security string"):
        _client(server).connect()
    monkeypatch.delenv("TORCHDH_OPCUA_SECURITY")
    monkeypatch.setenv("MY_PASSWORD", "secret")
    with pytest.raises(ValueError, match="MY_PASSWORD is set but MY_USER is not"):
        _client(server, user_env="MY_USER", password_env="MY_PASSWORD").connect()


def test_publish_rejects_ambiguous_input(server: SubstationServer) -> None:
    now = datetime.now(UTC)
    with pytest.raises(ValueError, match="None needs a Bad status"):
        server.publish({"ghi": None}, now)
    with pytest.raises(ValueError, match="timezone-aware"):
        server.publish({"ghi": 1.0}, datetime(2024, 1, 1))
    with pytest.raises(ValueError, match="unknown OPC UA status"):
        server.publish({"ghi": 1.0}, now, status={"ghi": "Broken"})
    with pytest.raises(ValueError, match="not measurement signals"):
        server.publish({SETPOINT: 1.0}, now)


def test_publish_is_cheap(server: SubstationServer) -> None:
    now = datetime.now(UTC)
    values = {s: 5.0 for s in SIGNALS}
    start = time.perf_counter()
    for _ in range(50):
        server.publish(values, now)
    per_call_ms = (time.perf_counter() - start) / 50 * 1e3
    print(f"SubstationServer.publish of 16 signals: {per_call_ms:.2f} ms per call")
    assert per_call_ms < 50.0


def test_loop_thread_runs_and_times_out() -> None:
    loop = LoopThread()
    cancelled = asyncio.Event()

    async def slow() -> None:
        try:
            await asyncio.sleep(10)
        except asyncio.CancelledError:
            cancelled.set()
            raise

    async def was_cancelled() -> bool:
        await asyncio.wait_for(cancelled.wait(), 1.0)
        return cancelled.is_set()

    try:
        assert loop.run(asyncio.sleep(0, result=41), 1.0) == 41
        start = time.perf_counter()
        with pytest.raises(TimeoutError, match="0.2 s"):
            loop.run(slow(), 0.2)
        assert time.perf_counter() - start < 1.0
        assert loop.run(was_cancelled(), 2.0)
        with pytest.raises(ZeroDivisionError):
            loop.run(_divide(), 1.0)
    finally:
        loop.close()
        loop.close()
    with pytest.raises(RuntimeError, match="closed"):
        loop.run(asyncio.sleep(0), 1.0)


async def _divide() -> float:
    return 1 / 0


def test_port_in_use_is_reported(server: SubstationServer) -> None:
    twin = SubstationServer(server.endpoint, ["ghi"])
    with pytest.raises(OSError, match="cannot listen on.*port in use"):
        twin.start()
    twin.stop()
