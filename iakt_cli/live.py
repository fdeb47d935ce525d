"""Live view: a run's log topics served over Foxglove's WebSocket protocol while it runs.

``iakt teach``, ``iakt replay`` and ``iakt planing`` with ``--live`` start a foxglove-sdk
WebSocket server (:func:`serving`) before any work and stop it on every way out. The server
advertises one channel per topic of the contract (the table it is given,
:func:`iakt_cli.tasks.registry.topics`: the topic, its schema name and JSON schema, ``json``
encoding), all of them at its start, before a
client can connect (foxglove-sdk 0.30 advertises a channel made later a moment before it takes
subscriptions to it: a client that subscribes at once is told "Unknown channel ID"). Every
:class:`~iakt_cli.logs.McapLog` opened while it runs gets a :class:`LiveLog`, which maps the log's
channels onto the server's: the log's writer hands each message it encodes to it as the bytes it
writes to the file (:meth:`LiveLog.records`, :meth:`LiveLog.message`), so the viewer and the
file get the same messages at the same log times (each log's from its start time: a command
that writes several logs starts the viewer's clock again with each). The last ``/scene`` message
(a log writes it once, at time 0) is sent again to each client that subscribes to it later (from
foxglove-sdk's subscribe callback, which may run a moment before the client takes messages on
that channel: such a client may miss it). The model attachment (``model.xml``) has no live
counterpart: the WebSocket protocol carries messages only.

Pacing (:class:`Pacer`): a simulation run sleeps at its tick boundaries so that its simulation
time does not run ahead of the wall time since its start times the pace (``--pace``, real time
by default); the sleep ends early on SIGINT or SIGTERM (:func:`iakt_cli.signals.pause`), which
then stops the run at its next tick boundary as without ``--live``.

The server is the only state: :func:`current` is None outside :func:`serving`, and a log or a
simulation that finds it None does nothing more for the live view (one check where it starts,
one per batch of messages encoded).
"""

from __future__ import annotations

import math
import time
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import NDArray

from iakt_cli import signals
from iakt_cli.contract import schema_bytes
from iakt_cli.errors import UsageError

if TYPE_CHECKING:
    import foxglove

INSTALL_HINT = "pip install 'iakt_cli[live]'"
DEFAULT_PORT = 8765
HOST = "127.0.0.1"  # the local machine only: the run's data is not served to the network
FRAME_S = 0.05  # [s] wall time between two batches of messages at most while paced
LATCHED = ("/scene",)  # topics sent once per log: sent again to a client that subscribes later
RECORD_HEADER = 31  # an MCAP Message record's bytes before its data (iakt_cli.msgfmt.MSG_HEADER)


@dataclass(frozen=True)
class LiveConfig:
    """A live view: the server's ``port`` (0: one the system picks) and the ``pace`` [x real
    time] the runs are held to."""

    port: int = DEFAULT_PORT
    pace: float = 1.0


def live_config(live: bool, port: int | None, pace: float | None) -> LiveConfig | None:
    """The live view the options ``--live``, ``--port``, ``--pace`` ask for (None: none); bad
    values and ``--port`` / ``--pace`` without ``--live`` are a :class:`UsageError`."""
    if not live:
        given = [name for name, v in (("--port", port), ("--pace", pace)) if v is not None]
        if given:
            raise UsageError(f"{' and '.join(given)}: only with --live")
        return None
    port = DEFAULT_PORT if port is None else port
    pace = 1.0 if pace is None else pace
    if not 0 <= port <= 65535:
        raise UsageError(f"--port {port}: a TCP port is 0 to 65535 (0: any free port)")
    if not (math.isfinite(pace) and pace > 0):
        raise UsageError(f"--pace {pace:g}: the pace is a positive multiple of real time")
    return LiveConfig(port, pace)


def pace_delay(sim_elapsed: float, wall_elapsed: float, pace: float) -> float:
    """[s] to sleep so that ``sim_elapsed`` [s] of simulation take ``sim_elapsed / pace`` [s] of
    wall time, ``wall_elapsed`` [s] having passed; 0 when the run is behind."""
    return max(0.0, sim_elapsed / pace - wall_elapsed)


class Pacer:
    """Holds simulation runs to ``pace`` x real time (module docstring) and keeps their totals
    (:meth:`achieved`)."""

    def __init__(self, pace: float) -> None:
        self.pace = pace
        self._sim0 = 0.0  # the current run's start: simulation time [s], wall clock [s]
        self._wall0 = time.monotonic()
        self._sim = 0.0  # the current run's simulated and wall time so far [s]
        self._wall = 0.0
        self._done = (0.0, 0.0)  # the earlier runs' simulated and wall time [s]

    def start(self, sim_t: float) -> None:
        """A simulation run starts at simulation time ``sim_t`` [s]."""
        self._done = (self._done[0] + self._sim, self._done[1] + self._wall)
        self._sim0, self._wall0 = sim_t, time.monotonic()
        self._sim = self._wall = 0.0

    def max_ticks(self, period: float) -> int:
        """The most control ticks (of ``period`` [s]) to run between two pacing waits: about
        :data:`FRAME_S` of wall time, so the messages reach the viewer in small batches."""
        return max(1, int(self.pace * FRAME_S / period))

    def wait(self, sim_t: float) -> None:
        """At simulation time ``sim_t`` [s]: sleep until the wall clock catches up (interrupted
        by a signal, which the caller's next tick-boundary check takes)."""
        sim = sim_t - self._sim0
        delay = pace_delay(sim, time.monotonic() - self._wall0, self.pace)
        if delay > 0:
            signals.pause(delay)
        self._sim, self._wall = sim, time.monotonic() - self._wall0

    def achieved(self) -> tuple[float, float]:
        """(simulated time, wall time) [s] of the runs paced so far, the current one included."""
        return self._done[0] + self._sim, self._done[1] + self._wall


def _listener(server: LiveServer, base: type) -> Any:
    """The server's callbacks (``base``: foxglove.websocket.ServerListener, whose other callbacks
    do nothing): the latched message of a channel to a client that subscribes to it, sent on the
    channel (every subscriber gets it again; an entity of the same id replaces itself)."""

    class Listener(base):  # type: ignore[misc,valid-type]
        def on_subscribe(self, client: Any, channel: Any) -> None:
            held = server.latched.get(channel.id)
            if held is not None:
                ch, data, log_time = held
                ch.log(data, log_time=log_time)

    return Listener()


class LiveServer:
    """The foxglove-sdk WebSocket server of one command (:func:`serving`) and its pacer; ``topics``:
    the contract's table, topic -> (schema name, JSON schema)."""

    def __init__(self, cfg: LiveConfig, topics: dict[str, tuple[str, dict[str, Any]]]) -> None:
        try:
            import foxglove
        except ImportError:
            raise UsageError(f"--live needs the foxglove-sdk package: {INSTALL_HINT}") from None
        self.cfg = cfg
        self.pacer = Pacer(cfg.pace)
        # channel id -> (channel, its latched message, its log time)
        self.latched: dict[int, tuple[foxglove.Channel, bytes, int]] = {}
        self._context = foxglove.Context()  # this server's channels only
        try:
            self._server = foxglove.start_server(
                name="iakt",
                host=HOST,
                port=cfg.port,
                server_listener=_listener(self, foxglove.ServerListener),
                context=self._context,
            )
        except RuntimeError as exc:  # foxglove-sdk's: "FoxgloveError: Failed to bind port: ..."
            text = str(exc).removeprefix("FoxgloveError: ")
            raise UsageError(f"--port {cfg.port}: the live server cannot listen on {HOST} ({text})") from None
        self.channels: dict[str, foxglove.Channel] = {
            topic: foxglove.Channel(
                topic,
                schema=foxglove.Schema(name=name, encoding="jsonschema", data=schema_bytes(schema)),
                message_encoding="json",
                context=self._context,
            )
            for topic, (name, schema) in topics.items()
        }
        self.port = int(self._server.port)
        self.url = f"ws://{HOST}:{self.port}"

    def open_log(self, channels: dict[int, str]) -> LiveLog:
        """The live side of a log whose ``channels`` are its channel ids and their topics."""
        return LiveLog(self, {cid: self.channels[topic] for cid, topic in channels.items()})

    def stop(self) -> None:
        self.latched.clear()
        try:
            self._server.stop()
        finally:
            for ch in self.channels.values():
                ch.close()


class LiveLog:
    """The live side of one :class:`~iakt_cli.logs.McapLog`: its channel ids and the server's
    channels of their topics; each message the log's writer encodes is logged on its channel with
    its log time."""

    def __init__(self, server: LiveServer, channels: dict[int, foxglove.Channel]) -> None:
        self.server = server
        self.channels = channels
        self.latched = {cid for cid, ch in channels.items() if ch.topic() in LATCHED}

    def records(
        self,
        out: NDArray[np.uint8],
        offsets: NDArray[np.int64],
        end: int,
        channels: NDArray[np.int64],
        times: NDArray[np.int64],
    ) -> None:
        """Messages just encoded: MCAP Message records laid one after the other in ``out`` at
        ``offsets`` (in order; the last ends at ``end``), on the log's ``channels`` at log
        ``times`` [ns]."""
        if not len(offsets):
            return
        first = int(offsets[0])
        buf = out[first : int(end)].tobytes()
        starts = (offsets - first + RECORD_HEADER).tolist()
        stops = [*(offsets[1:] - first).tolist(), int(end) - first]
        chs = self.channels
        for s, e, c, t in zip(starts, stops, channels.tolist(), times.tolist(), strict=True):
            chs[c].log(buf[s:e], log_time=t)

    def message(self, channel: int, data: bytes, log_time: int) -> None:
        """One message written whole (a scene update) on the log's ``channel``."""
        ch = self.channels[channel]
        ch.log(data, log_time=log_time)
        if channel in self.latched:
            self.server.latched[ch.id()] = (ch, data, log_time)

    def close(self) -> None:
        """The log is finished: nothing more of it is sent (the server keeps its channels and
        the last scene)."""
        self.channels = {}


_current: list[LiveServer] = []


def current() -> LiveServer | None:
    """The command's live server (inside :func:`serving`), else None."""
    return _current[-1] if _current else None


@contextmanager
def serving(
    cfg: LiveConfig | None, topics: dict[str, tuple[str, dict[str, Any]]]
) -> Iterator[LiveServer | None]:
    """The live server of ``cfg`` for the block (None: none) with a channel for each of
    ``topics`` (:class:`LiveServer`), stopped however the block ends. A port in use or
    foxglove-sdk missing: a :class:`UsageError` before the block runs."""
    if cfg is None:
        yield None
        return
    server = LiveServer(cfg, topics)
    _current.append(server)
    try:
        yield server
    finally:
        _current.remove(server)
        server.stop()
