"""OPC UA link of the supervisory controller (asyncua 2.1.0): the controller's client :class:`OpcUaIO` and the
:class:`SubstationServer` (the simulated substation, the tests' stand-in PLC), each on a :class:`LoopThread`.

:class:`SubstationServer`'s nodes (a real PLC may use any: the controller gets a signal -> NodeId map):
``ns=<idx>;s=Substation.<signal>`` under ``Objects/Substation`` in the namespace ``urn:torchdh:substation``.
Measurements are read-only Doubles; the commands ``supply_temp_setpoint`` (Double, C) and ``heartbeat`` (UInt32,
wraps at 2**32) are writable; a variable reads ``BadWaitingForInitialData`` until first written. A NodeId may name
its namespace by URI (``nsu=<uri>;s=...``), resolved at every (re)connect.

Security: the security string (``Policy,Mode,certificate,private_key[,server_certificate]``), the user name and the
password come ONLY from environment variables (``TORCHDH_OPCUA_SECURITY``, ``TORCHDH_OPCUA_USER``,
``TORCHDH_OPCUA_PASSWORD``); none set: an unencrypted anonymous session, with one warning per endpoint.

Reconnects: a failed request drops the session, reconnects ONCE and repeats the request once, else raises
:class:`IOUnavailable`; each step is bounded by ``timeout_s``. asyncua's own ``auto_reconnect`` is off.
"""

from __future__ import annotations

import asyncio
import concurrent.futures
import contextlib
import functools
import ipaddress
import logging
import math
import os
import socket
import threading
from collections.abc import Awaitable, Callable, Coroutine, Mapping, Sequence
from datetime import UTC, datetime
from typing import Any, TypeVar
from urllib.parse import urlsplit

from asyncua import Client, Server, ua

from torchdh.deploy.clock import as_utc
from torchdh.deploy.signals import COMMANDS, HEARTBEAT, SETPOINT, IOUnavailable, Reading

__all__ = ["IOUnavailable", "LoopThread", "OpcUaIO", "SubstationServer", "free_port"]

_log = logging.getLogger(__name__)
_T = TypeVar("_T")

#: Namespace URI and object name of :class:`SubstationServer`.
DEFAULT_NAMESPACE = "urn:torchdh:substation"
DEFAULT_OBJECT = "Substation"
#: Variant type of each command on the wire; every other signal is Double.
COMMAND_TYPES: dict[str, ua.VariantType] = {SETPOINT: ua.VariantType.Double, HEARTBEAT: ua.VariantType.UInt32}
_UINT32 = 2**32
#: Margin (s) the loop thread waits beyond the coroutine's own bounds before it gives up on it.
_LOOP_MARGIN_S = 1.0
_IO_ERRORS = (OSError, TimeoutError, asyncio.TimeoutError, ua.UaError, EOFError)
#: asyncua warnings of expected situations: a revised session timeout, the teardown of a lost connection.
_BENIGN = (
    "Requested session timeout to be",
    "close_session was called but connection is closed",
    "close_secure_channel was called but connection is closed",
    "disconnect_socket was called but transport is None",
)
_NOISY_LOGGERS = (
    "asyncua.client.client", "asyncua.client.ua_session.UaSession",
    "asyncua.client.ua_client.UaClient", "asyncua.client.ua_client.UASocketProtocol",
)  # fmt: skip
_warned_insecure: set[str] = set()


def _benign_filter(record: logging.LogRecord) -> bool:
    return record.levelno >= logging.ERROR or not str(record.msg).startswith(_BENIGN)


@functools.cache
def _quiet_asyncua() -> None:
    """Drop asyncua's benign client warnings and its per-request INFO logs (once per process)."""
    for name in _NOISY_LOGGERS:
        logging.getLogger(name).addFilter(_benign_filter)
    asyncua_logger = logging.getLogger("asyncua")
    if asyncua_logger.level == logging.NOTSET:
        asyncua_logger.setLevel(logging.WARNING)


def _utc(stamp: datetime | None) -> datetime | None:
    if stamp is None:
        return None
    return stamp.replace(tzinfo=UTC) if stamp.tzinfo is None else stamp.astimezone(UTC)


def _describe(exc: BaseException) -> str:
    text = str(exc)
    return f"{type(exc).__name__}: {text}" if text else type(exc).__name__


class LoopThread:
    """An asyncio event loop running in a daemon thread; :meth:`run` executes a coroutine on it and waits."""

    def __init__(self, name: str = "torchdh-opcua") -> None:
        self._loop = asyncio.new_event_loop()
        self._thread = threading.Thread(target=self._serve, name=name, daemon=True)
        self.closed = False
        self._thread.start()

    def _serve(self) -> None:
        asyncio.set_event_loop(self._loop)
        self._loop.run_forever()

    def run(self, coro: Coroutine[Any, Any, _T], timeout: float) -> _T:
        """Run ``coro`` on the loop and return its result (its exceptions propagate); TimeoutError (the coroutine
        cancelled) after ``timeout`` s."""
        if self.closed:
            coro.close()
            raise RuntimeError("LoopThread is closed; create a new one")
        if threading.current_thread() is self._thread:
            coro.close()
            raise RuntimeError("LoopThread.run called from its own loop thread (it would deadlock); await instead")
        future = asyncio.run_coroutine_threadsafe(coro, self._loop)
        try:
            return future.result(timeout)
        except concurrent.futures.TimeoutError:
            if future.done() and not future.cancelled():  # finished right at the deadline: its own timeout
                raise
            future.cancel()
            raise TimeoutError(f"coroutine did not finish within {timeout:g} s (cancelled)") from None

    def close(self) -> None:
        """Cancel the loop's remaining tasks, stop the loop and join the thread (idempotent)."""
        if self.closed:
            return
        self.closed = True

        async def _cancel_all() -> None:
            tasks = [t for t in asyncio.all_tasks() if t is not asyncio.current_task()]
            for task in tasks:
                task.cancel()
            await asyncio.gather(*tasks, return_exceptions=True)
            await self._loop.shutdown_asyncgens()

        try:
            asyncio.run_coroutine_threadsafe(_cancel_all(), self._loop).result(5.0)
        except (concurrent.futures.TimeoutError, RuntimeError):
            _log.warning("LoopThread.close: some tasks did not finish within 5 s")
        self._loop.call_soon_threadsafe(self._loop.stop)
        self._thread.join(5.0)
        if not self._thread.is_alive():
            self._loop.close()


def to_reading(dv: ua.DataValue) -> Reading:
    """One OPC UA DataValue as a :class:`Reading` (value NaN when absent or non-numeric)."""
    status = dv.StatusCode if dv.StatusCode is not None else ua.StatusCode()
    raw = dv.Value.Value if dv.Value is not None else None
    good, name = status.is_good(), status.name
    if raw is None:
        value = math.nan
    elif isinstance(raw, int | float):
        value = float(raw)
    else:  # a string, a structure, an array: not a measurement
        value, good, name = math.nan, False, f"{name} (non-numeric {type(raw).__name__})"
    return Reading(value=value, good=good, source_time=_utc(dv.SourceTimestamp), status=name)


class OpcUaIO:
    """The controller's OPC UA client: batched, bounded reads and writes over one session.

    Args:
        endpoint: server URL, e.g. ``opc.tcp://plc.local:4840``.
        nodes: signal name -> NodeId string (``ns=2;s=Substation.outdoor_temp`` or ``nsu=<uri>;s=...``).
        timeout_s: bound (s) on each request and on each (re)connect.
        security_env, user_env, password_env: the environment variables of the security string, user, password.
    """

    def __init__(
        self, endpoint: str, nodes: Mapping[str, str], *, timeout_s: float = 2.0,
        security_env: str = "TORCHDH_OPCUA_SECURITY", user_env: str = "TORCHDH_OPCUA_USER",
        password_env: str = "TORCHDH_OPCUA_PASSWORD",
    ) -> None:  # fmt: skip
        if not nodes:
            raise ValueError("OpcUaIO needs at least one signal -> NodeId entry in nodes")
        if timeout_s <= 0:
            raise ValueError(f"timeout_s must be > 0 s, got {timeout_s}")
        self.endpoint = endpoint
        self.timeout_s = float(timeout_s)
        self._node_strings = dict(nodes)
        self._parsed: dict[str, ua.NodeId] = {}
        for signal, text in self._node_strings.items():
            try:
                self._parsed[signal] = ua.NodeId.from_string(text)
            except (ua.UaError, ValueError) as exc:
                raise ValueError(f"signal {signal!r}: cannot parse NodeId {text!r} ({_describe(exc)})") from exc
        self._env = (security_env, user_env, password_env)
        self._lock = threading.RLock()
        self._loop: LoopThread | None = None
        self._client: Client | None = None
        self._resolved: dict[str, ua.NodeId] = {}
        _quiet_asyncua()

    @property
    def signals(self) -> list[str]:
        """The measurement signals of the mapping (every mapped name but the commands), in mapping order."""
        return [s for s in self._node_strings if s not in COMMANDS]

    @property
    def connected(self) -> bool:
        return self._client is not None

    def connect(self) -> None:
        """Open the session, resolve ``nsu=`` namespaces and check every node is a Variable: IOUnavailable when the
        server cannot be reached, ValueError for a malformed security environment or a node that is no variable."""
        with self._lock:
            if self._client is None:
                self._open(strict=True)

    def close(self) -> None:
        """Close the session and stop the loop thread (idempotent)."""
        with self._lock:
            if self._loop is None:
                return
            self._discard_client(warn=True)
            self._loop.close()
            self._loop = None

    def __enter__(self) -> OpcUaIO:
        self.connect()
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def read(self, signals: Sequence[str]) -> dict[str, Reading]:
        """Read ``signals`` in ONE Read request: signal -> :class:`Reading` (ValueError: a signal is not mapped;
        IOUnavailable: the read failed, also after one reconnect)."""
        names = list(dict.fromkeys(signals))
        self._check_mapped(names, "read")
        if not names:
            return {}

        async def op(client: Client) -> list[ua.DataValue]:
            ids = [self._resolved[name] for name in names]
            return await client.uaclient.read_attributes(ids, ua.AttributeIds.Value)

        values = self._call(op, "read")
        if len(values) != len(names):
            raise IOUnavailable(f"OPC UA {self.endpoint}: read of {len(names)} nodes returned {len(values)} values")
        return {name: to_reading(dv) for name, dv in zip(names, values)}

    def write(self, values: Mapping[str, float | int]) -> None:
        """Write ``values`` (``heartbeat`` as UInt32 modulo 2**32, anything else as Double), stamped now; the
        heartbeat last, in its own request, once every other value was accepted (ValueError: a signal not mapped
        or a value not finite; IOUnavailable: a value refused, or the write failed after one reconnect)."""
        names = list(values)
        self._check_mapped(names, "write")
        variants = {name: self._variant(name, values[name]) for name in names}  # all checked before any write
        for group in ([n for n in names if n != HEARTBEAT], [n for n in names if n == HEARTBEAT]):
            if group:
                self._write_request(group, [variants[name] for name in group])

    def _write_request(self, names: Sequence[str], variants: Sequence[ua.Variant]) -> None:
        """One Write request of ``names``; IOUnavailable naming every refused node."""

        async def op(client: Client) -> list[ua.StatusCode]:
            stamp = datetime.now(UTC)
            dvs = [ua.DataValue(variant, SourceTimestamp=stamp) for variant in variants]
            nodes = [client.get_node(self._resolved[name]) for name in names]
            return await client.write_values(nodes, dvs, raise_on_partial_error=False)

        results = self._call(op, "write")
        refused = [
            f"{n} ({self._node_strings[n]}): {code.name}" for n, code in zip(names, results) if not code.is_good()
        ]
        if refused:
            raise IOUnavailable(f"OPC UA {self.endpoint}: the server refused the write of " + "; ".join(refused))

    def _check_mapped(self, names: Sequence[str], what: str) -> None:
        unknown = [name for name in names if name not in self._node_strings]
        if unknown:
            raise ValueError(
                f"cannot {what} {unknown}: no NodeId mapped for them (mapped: {sorted(self._node_strings)})"
            )

    @staticmethod
    def _variant(name: str, value: float | int) -> ua.Variant:
        if name == HEARTBEAT:
            if isinstance(value, float) and not value.is_integer():
                raise ValueError(f"{HEARTBEAT} must be an integer counter, got {value!r}")
            return ua.Variant(int(value) % _UINT32, ua.VariantType.UInt32)
        number = float(value)
        if not math.isfinite(number):
            raise ValueError(f"refusing to write a non-finite {name} = {value!r}")
        return ua.Variant(number, ua.VariantType.Double)

    def _call(self, op: Callable[[Client], Awaitable[_T]], what: str) -> _T:
        """Run ``op`` on the session with the reconnect-once rule (module docstring)."""
        with self._lock:
            if self._client is None:
                self._open(strict=False)
                return self._attempt(op, what, retry=True)
            try:
                return self._attempt(op, what, retry=False)
            except _IO_ERRORS as first:
                _log.warning("OPC UA %s: %s failed (%s); reconnecting once", self.endpoint, what, _describe(first))
                self._discard_client()
                self._open(strict=False, after=first)
                return self._attempt(op, what, retry=True)

    def _attempt(self, op: Callable[[Client], Awaitable[_T]], what: str, *, retry: bool) -> _T:
        assert self._loop is not None and self._client is not None
        client = self._client

        async def bounded() -> _T:
            return await asyncio.wait_for(op(client), self.timeout_s)

        try:
            return self._loop.run(bounded(), self.timeout_s + _LOOP_MARGIN_S)
        except _IO_ERRORS as exc:
            if not retry:
                raise
            self._discard_client()
            raise IOUnavailable(f"OPC UA {self.endpoint}: {what} failed after reconnecting ({_describe(exc)})") from exc

    def _discard_client(self, *, warn: bool = False) -> None:
        """Drop the session (``warn``: log a failure to close it)."""
        if self._client is None or self._loop is None:
            return
        client, self._client = self._client, None
        try:
            self._loop.run(self._drop(client), self.timeout_s * 2 + _LOOP_MARGIN_S)
        except (TimeoutError, RuntimeError) as exc:
            if warn:
                _log.warning("OPC UA %s: closing the session failed (%s)", self.endpoint, _describe(exc))

    def _open(self, *, strict: bool, after: BaseException | None = None) -> None:
        """Connect; on failure raise IOUnavailable (strict: mapping and environment errors as ValueError)."""
        if self._loop is None or self._loop.closed:
            self._loop = LoopThread(name=f"torchdh-opcua-{self.endpoint}")
        try:
            client, resolved = self._loop.run(self._connect(), self.timeout_s * 3 + _LOOP_MARGIN_S)
        except ValueError as exc:
            if strict:
                raise
            raise IOUnavailable(f"OPC UA {self.endpoint}: reconnected but {exc}") from exc
        except _IO_ERRORS as exc:
            cause = f"; the failure before: {_describe(after)}" if after is not None else ""
            raise IOUnavailable(
                f"OPC UA {self.endpoint}: cannot connect ({_describe(exc)}){cause}. "
                "Check the server runs and the endpoint URL and port are right."
            ) from exc
        self._client, self._resolved = client, resolved

    def _security_from_env(self) -> tuple[str | None, str | None, str | None]:
        security_env, user_env, password_env = self._env
        security, user, password = (os.environ.get(name) or None for name in self._env)
        if password is not None and user is None:
            raise ValueError(f"{password_env} is set but {user_env} is not; set both or neither")
        if security is None and user is None and self.endpoint not in _warned_insecure:
            _warned_insecure.add(self.endpoint)
            message = "OPC UA %s: no security (%s, %s unset): unencrypted anonymous session"
            _log.warning(message, self.endpoint, security_env, user_env)
        return security, user, password

    async def _connect(self) -> tuple[Client, dict[str, ua.NodeId]]:
        security, user, password = self._security_from_env()
        client = Client(self.endpoint, timeout=self.timeout_s, auto_reconnect=False)
        try:
            if user is not None:
                client.set_user(user)
            if password is not None:
                client.set_password(password)
            if security is not None:
                try:
                    await asyncio.wait_for(client.set_security_string(security), self.timeout_s)
                except (ua.UaError, AttributeError, ValueError, FileNotFoundError) as exc:
                    if isinstance(exc, ua.UaStatusCodeError):
                        raise
                    raise ValueError(
                        f"{self._env[0]} is not a usable security string 'Policy,Mode,certificate,private_key"
                        f"[,server_certificate]' ({_describe(exc)})"
                    ) from exc
            await asyncio.wait_for(client.connect(), self.timeout_s)
            resolved = await asyncio.wait_for(self._resolve(client), self.timeout_s)
        except BaseException:
            await self._drop(client)
            raise
        return client, resolved

    async def _resolve(self, client: Client) -> dict[str, ua.NodeId]:
        """NodeIds with ``nsu=`` turned into indices; checks every node is a Variable (one Read request)."""
        uris = {signal: getattr(parsed, "NamespaceUri", None) for signal, parsed in self._parsed.items()}
        namespaces = await client.get_namespace_array() if any(uris.values()) else []
        resolved: dict[str, ua.NodeId] = {}
        for signal, parsed in self._parsed.items():
            uri = uris[signal]
            if uri and uri not in namespaces:
                raise ValueError(
                    f"signal {signal!r}: namespace {uri!r} of NodeId {self._node_strings[signal]!r} is not on the "
                    f"server (its namespaces: {namespaces})"
                )
            index = namespaces.index(uri) if uri else parsed.NamespaceIndex
            resolved[signal] = ua.NodeId(parsed.Identifier, index, parsed.NodeIdType)
        classes = await client.uaclient.read_attributes(list(resolved.values()), ua.AttributeIds.NodeClass)
        problems = []
        for signal, dv in zip(resolved, classes):
            where = f"{signal!r} -> {self._node_strings[signal]!r}"
            if dv.StatusCode is not None and not dv.StatusCode.is_good():
                problems.append(f"{where}: {dv.StatusCode.name}")
            elif (node_class := dv.Value.Value if dv.Value is not None else None) != ua.NodeClass.Variable:
                problems.append(f"{where}: not a Variable (NodeClass {node_class})")
        if problems:
            raise ValueError(f"OPC UA {self.endpoint}: node mapping does not match the server: " + "; ".join(problems))
        return resolved

    async def _drop(self, client: Client) -> None:
        """Close a session whether or not its connection still lives (no error logs for a dead one)."""
        for step in (client.close_session, client.close_secure_channel):
            with contextlib.suppress(Exception, asyncio.CancelledError):  # the connection may be gone already
                await asyncio.wait_for(step(), self.timeout_s)
        with contextlib.suppress(Exception):
            client.disconnect_socket()


def free_port(host: str = "127.0.0.1") -> int:
    """A TCP port that was free on ``host`` a moment ago (the OS picks it)."""
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as sock:
        sock.bind((host, 0))
        return int(sock.getsockname()[1])


def _status(name: str) -> ua.StatusCode:
    code = getattr(ua.StatusCodes, name, None)
    if not isinstance(code, int):
        raise ValueError(
            f"unknown OPC UA status name {name!r} (e.g. 'Good', 'BadSensorFailure', 'UncertainLastUsableValue')"
        )
    return ua.StatusCode(code)


def is_loopback(endpoint: str) -> bool:
    """Whether the host of the ``opc.tcp://host:port/...`` URL ``endpoint`` is a loopback address."""
    host = urlsplit(endpoint).hostname or ""
    if host == "localhost":
        return True
    try:
        return ipaddress.ip_address(host).is_loopback
    except ValueError:  # a host name: it may resolve to any interface
        return False


class SubstationServer:
    """An OPC UA server exposing a substation's signals (node layout in the module docstring).

    Args:
        endpoint: URL to listen on, e.g. ``opc.tcp://127.0.0.1:4840/torchdh/``.
        signals: the measurement signals; the commands ``supply_temp_setpoint`` and ``heartbeat`` are always added.
        initial: measurement -> value published (Good, source time = start) at every start.
    """

    def __init__(self, endpoint: str, signals: Sequence[str], *, initial: Mapping[str, float] | None = None) -> None:
        self.endpoint = endpoint
        self._measurements = [s for s in dict.fromkeys(signals) if s not in COMMANDS]
        self._initial = dict(initial or {})
        bad = sorted(set(self._initial) - set(self._measurements))
        if bad:
            raise ValueError(f"initial values for {bad}, which are not measurement signals of this server")
        self._loop: LoopThread | None = None
        self._server: Server | None = None
        self._ids: dict[str, ua.NodeId] = {}
        _quiet_asyncua()
        if not is_loopback(endpoint):
            _log.warning(
                "SubstationServer %s listens beyond loopback WITHOUT security: anyone who reaches it reads the "
                "substation and writes its setpoint, anonymously and unencrypted. Listen on 127.0.0.1 unless "
                "another machine must connect, and then only on a trusted network",
                endpoint,
            )

    def start(self) -> None:
        """Build the address space and listen (about 1.5 s: asyncua loads the standard nodes)."""
        if self._server is not None:
            return
        if self._loop is None or self._loop.closed:
            self._loop = LoopThread(name=f"torchdh-opcua-server-{self.endpoint}")
        self._loop.run(self._start(), 30.0)

    def stop(self) -> None:
        """Stop listening, drop the client connections and the loop thread (idempotent)."""
        if self._loop is None:
            return
        if self._server is not None:
            self._loop.run(self._stop(), 30.0)
        self._loop.close()
        self._loop = None

    def restart(self) -> None:
        """Stop, then start on the same endpoint; values published before are lost (re-publish them)."""
        if self._server is not None and self._loop is not None:
            self._loop.run(self._stop(), 30.0)
        self.start()

    def __enter__(self) -> SubstationServer:
        self.start()
        return self

    def __exit__(self, *exc: object) -> None:
        self.stop()

    def node_ids(self) -> dict[str, str]:
        """Signal -> NodeId string (``ns=<idx>;s=<object>.<signal>``), measurements then commands."""
        if not self._ids:
            raise RuntimeError(
                "SubstationServer.node_ids: start() the server first (the namespace index is known then)"
            )
        return {signal: node.to_string() for signal, node in self._ids.items()}

    def publish(
        self, values: Mapping[str, float | None], source_time: datetime, *,
        status: Mapping[str, str] | None = None, source_times: Mapping[str, datetime] | None = None,
    ) -> None:  # fmt: skip
        """Write measurements server-side in one batch (one Write service call inside the server).

        Args:
            values: measurement -> value (NaN allowed; None only with a Bad status, e.g. ``BadSensorFailure``).
            source_time: SourceTimestamp of every value (timezone-aware).
            status: measurement -> status name (default ``Good``).
            source_times: measurement -> SourceTimestamp overriding ``source_time``.
        """
        server, loop = self._require_running("publish")
        status, source_times = dict(status or {}), dict(source_times or {})
        unknown = sorted((set(values) | set(status) | set(source_times)) - set(self._measurements))
        if unknown:
            raise ValueError(f"publish: {unknown} are not measurement signals of this server {self._measurements}")
        extra = sorted((set(status) | set(source_times)) - set(values))
        if extra:
            raise ValueError(f"publish: status or source time given for {extra} without a value")
        writes = self._value_writes(values, as_utc(source_time, "source_time"), status, source_times)
        if not writes:
            return
        results = loop.run(self._write(server, writes), 10.0)
        refused = [f"{w.NodeId.to_string()}: {r.name}" for w, r in zip(writes, results) if not r.is_good()]
        if refused:
            raise RuntimeError("publish: the server refused " + "; ".join(refused))

    def _value_writes(
        self, values: Mapping[str, float | None], default_time: datetime, status: Mapping[str, str],
        source_times: Mapping[str, datetime],
    ) -> list[ua.WriteValue]:  # fmt: skip
        """The server-side writes of ``values`` (``status`` and ``source_times`` as :meth:`publish`)."""
        now = datetime.now(UTC)
        writes = []
        for signal, value in values.items():
            code = _status(status.get(signal, "Good"))
            if value is None:
                if not code.is_bad():
                    raise ValueError(f"publish: {signal} is None with status {code.name}; None needs a Bad status")
                variant = ua.Variant(None, ua.VariantType.Null)
            else:
                variant = ua.Variant(float(value), ua.VariantType.Double)
            stamp = default_time
            if signal in source_times:
                stamp = as_utc(source_times[signal], f"source_times[{signal!r}]")
            dv = ua.DataValue(variant, StatusCode=code, SourceTimestamp=stamp, ServerTimestamp=now)
            writes.append(ua.WriteValue(NodeId=self._ids[signal], AttributeId=ua.AttributeIds.Value, Value=dv))
        return writes

    def command(self, name: str) -> tuple[float | int | None, datetime | None]:
        """The last value a client wrote to a command and its SourceTimestamp; (None, None) before any write."""
        if name not in COMMANDS:
            raise ValueError(f"command: {name!r} is not a command, expected one of {COMMANDS}")
        server, loop = self._require_running("command")
        node_id = self._ids[name]

        async def read() -> ua.DataValue:
            return server.iserver.aspace.read_attribute_value(node_id, ua.AttributeIds.Value)

        dv = loop.run(read(), 10.0)
        if dv.StatusCode is not None and not dv.StatusCode.is_good():
            return None, None
        raw = dv.Value.Value if dv.Value is not None else None
        if raw is None:
            return None, _utc(dv.SourceTimestamp)
        return (int(raw) if name == HEARTBEAT else float(raw)), _utc(dv.SourceTimestamp)

    def _require_running(self, what: str) -> tuple[Server, LoopThread]:
        if self._server is None or self._loop is None:
            raise RuntimeError(f"SubstationServer.{what}: the server is not running; call start()")
        return self._server, self._loop

    @staticmethod
    async def _write(server: Server, writes: list[ua.WriteValue]) -> list[ua.StatusCode]:
        return await server.iserver.attribute_service.write(ua.WriteParameters(NodesToWrite=writes))

    async def _start(self) -> None:
        server = Server()
        await server.init()
        server.set_endpoint(self.endpoint)
        server.set_server_name(f"torchdh {DEFAULT_OBJECT}")
        # No certificate: offer only the open endpoint and anonymous logins, so asyncua has nothing to warn about.
        server.set_security_policy([ua.SecurityPolicyType.NoSecurity])
        server.set_identity_tokens([ua.AnonymousIdentityToken])
        server.disable_clock()  # no 1 s CurrentTime task: stop() returns at once
        index = await server.register_namespace(DEFAULT_NAMESPACE)
        obj = await server.nodes.objects.add_object(
            ua.NodeId(DEFAULT_OBJECT, index), ua.QualifiedName(DEFAULT_OBJECT, index)
        )
        ids: dict[str, ua.NodeId] = {}
        waiting = ua.StatusCode(ua.StatusCodes.BadWaitingForInitialData)
        for signal in [*self._measurements, *COMMANDS]:
            vtype = COMMAND_TYPES.get(signal, ua.VariantType.Double)
            node_id = ua.NodeId(f"{DEFAULT_OBJECT}.{signal}", index)
            var = await obj.add_variable(
                node_id, ua.QualifiedName(signal, index), ua.Variant(0 if signal == HEARTBEAT else 0.0, vtype)
            )
            if signal in COMMANDS:
                await var.set_writable()
            await server.write_attribute_value(node_id, ua.DataValue(ua.Variant(None, ua.VariantType.Null), waiting))
            ids[signal] = node_id
        try:
            await server.start()
        except OSError as exc:
            raise OSError(
                f"SubstationServer cannot listen on {self.endpoint} ({_describe(exc)}); is the port in use?"
            ) from exc
        self._server, self._ids = server, ids
        if self._initial:
            await self._write(server, self._value_writes(self._initial, datetime.now(UTC), {}, {}))

    async def _stop(self) -> None:
        server, self._server = self._server, None
        if server is not None:
            await server.stop()
