"""MCAP logs (the topic contract) and CSV recordings: writing, reading, crash-safe finishing.

The topic contract (topics, schemas, metadata records) is the table in :mod:`iakt_cli.contract`;
every log writes its default topics, and task topics (``/task/state``, ``/plane/cut``) on request.

Reading logs back (and CSV recordings) lives in :mod:`iakt_cli.recordings`.

Files are written as ``NAME.mcap.part`` and renamed to ``NAME.mcap`` when complete, or to
``NAME.incomplete.mcap`` (still a valid, finished MCAP file) when the run failed or was
interrupted — no half-written file looks complete.
"""

from __future__ import annotations

import json
import os
from pathlib import Path
from typing import IO, Any

import numpy as np
from numpy.typing import NDArray

from iakt_cli.contract import DEFAULT_TOPICS, META_INTERVAL, META_RUN, META_STATUS, SCHEMAS, schema_bytes
from iakt_cli.contract import TOPICS as CONTRACT_TOPICS
from iakt_cli.mcap_writer import FastMcapWriter

__all__ = ["DEFAULT_TOPICS", "McapLog", "SCHEMAS", "TOPICS", "write_json_atomic"]

TOPICS = CONTRACT_TOPICS  # every contract topic -> its schema name (the contract's table)

_POSE = (
    '{"timestamp":{"sec":%d,"nsec":%d},"frame_id":"world","pose":{"position":'
    '{"x":%.9g,"y":%.9g,"z":%.9g},"orientation":{"x":%.9g,"y":%.9g,"z":%.9g,"w":%.9g}}}'
)
_WRENCH = (
    '{"timestamp":{"sec":%d,"nsec":%d},"frame_id":"world","force":{"x":%.6g,"y":%.6g,'
    '"z":%.6g},"torque":{"x":%.6g,"y":%.6g,"z":%.6g}}'
)


_ARR_FMT: dict[int, str] = {}


def _fmt_arr(a: NDArray[np.float64]) -> str:
    n = len(a)
    f = _ARR_FMT.get(n)
    if f is None:
        f = _ARR_FMT[n] = "[" + ",".join(["%.9g"] * n) + "]"
    return f % tuple(a.tolist())


class McapLog:
    """Writes one run's log. Use as a context manager or call :meth:`close` in a ``finally``."""

    def __init__(
        self,
        path: Path,
        metadata: dict[str, Any],
        topics: list[str] | None = None,
        extra_topics: tuple[str, ...] | list[str] = (),
    ) -> None:
        """``topics``: the channels to open (default: the contract's default topics);
        ``extra_topics``: contract topics beyond those, e.g. ``("/task/state",)``."""
        chosen = list(dict.fromkeys([*(topics or DEFAULT_TOPICS), *extra_topics]))
        unknown = [t for t in chosen if t not in CONTRACT_TOPICS]
        if unknown:
            raise ValueError(f"topic(s) {unknown} not in the contract; valid: {', '.join(CONTRACT_TOPICS)}")
        self.final_path = Path(path)
        self.part_path = self.final_path.with_name(self.final_path.name + ".part")
        self.final_path.parent.mkdir(parents=True, exist_ok=True)
        self._fh: IO[bytes] = open(self.part_path, "wb")
        # small chunks: an abrupt kill loses at most ~0.25 MB of the newest data
        self.w = FastMcapWriter(self._fh, chunk_size=256 * 1024)
        self._ch: dict[str, int] = {}
        schema_ids: dict[str, int] = {}
        for topic in chosen:
            sname = CONTRACT_TOPICS[topic]
            if sname not in schema_ids:
                schema_ids[sname] = self.w.register_schema(
                    name=sname, encoding="jsonschema", data=schema_bytes(sname)
                )
            self._ch[topic] = self.w.register_channel(
                topic=topic, message_encoding="json", schema_id=schema_ids[sname]
            )
        self.w.add_metadata(
            META_RUN, {k: v if isinstance(v, str) else json.dumps(v) for k, v in metadata.items()}
        )
        self._seq = 0
        self.closed = False

    def __enter__(self) -> McapLog:
        return self

    def __exit__(self, exc_type: object, exc: object, tb: object) -> None:
        """Finish as complete, or as incomplete when the block raised."""
        if exc_type is None:
            self.close(True)
        else:
            self.close(False, f"stopped by {getattr(exc_type, '__name__', 'an exception')}")

    def _add(self, topic: str, t_ns: int, payload: str) -> None:
        self._seq += 1
        self.w.add_message(self._ch[topic], t_ns, payload.encode(), t_ns, self._seq)

    def pose(self, topic: str, t_ns: int, x: NDArray[np.float64], quat_wxyz: NDArray[np.float64]) -> None:
        s, n = divmod(t_ns, 1_000_000_000)
        self._add(
            topic,
            t_ns,
            _POSE % (s, n, x[0], x[1], x[2], quat_wxyz[1], quat_wxyz[2], quat_wxyz[3], quat_wxyz[0]),
        )

    def wrench(self, topic: str, t_ns: int, F: NDArray[np.float64]) -> None:
        s, n = divmod(t_ns, 1_000_000_000)
        self._add(topic, t_ns, _WRENCH % (s, n, F[0], F[1], F[2], F[3], F[4], F[5]))

    def joints(
        self,
        t_ns: int,
        names: str,
        q: NDArray[np.float64],
        qd: NDArray[np.float64],
        tau: NDArray[np.float64],
    ) -> None:
        s, n = divmod(t_ns, 1_000_000_000)
        self._add(
            "/joint_states",
            t_ns,
            '{"timestamp":{"sec":%d,"nsec":%d},"name":%s,"position":%s,"velocity":%s,'
            '"effort":%s}' % (s, n, names, _fmt_arr(q), _fmt_arr(qd), _fmt_arr(tau)),
        )

    def controller(
        self,
        t_ns: int,
        mode: str,
        k: NDArray[np.float64],
        D: NDArray[np.float64],
        f_fwd: NDArray[np.float64],
        contact: bool,
    ) -> None:
        s, n = divmod(t_ns, 1_000_000_000)
        self._add(
            "/controller/state",
            t_ns,
            '{"timestamp":{"sec":%d,"nsec":%d},"mode":"%s","stiffness":%s,"damping":%s,'
            '"f_fwd":%s,"contact":%s}'
            % (
                s,
                n,
                mode,
                _fmt_arr(k),
                _fmt_arr(D),
                _fmt_arr(f_fwd),
                "true" if contact else "false",
            ),
        )

    def dmp(self, t_ns: int, phase: float, desired: NDArray[np.float64], dims: str, C_c: float) -> None:
        s, n = divmod(t_ns, 1_000_000_000)
        self._add(
            "/dmp/state",
            t_ns,
            '{"timestamp":{"sec":%d,"nsec":%d},"phase":%.9g,"desired":%s,"dims":%s,'
            '"C_c":%.9g}' % (s, n, phase, _fmt_arr(desired), dims, C_c),
        )

    def tf(self, t_ns: int, frames: list[tuple[str, str, NDArray[np.float64], NDArray[np.float64]]]) -> None:
        s, n = divmod(t_ns, 1_000_000_000)
        items = [
            '{"timestamp":{"sec":%d,"nsec":%d},"parent_frame_id":"%s","child_frame_id":"%s",'
            '"translation":{"x":%.7g,"y":%.7g,"z":%.7g},"rotation":{"x":%.7g,"y":%.7g,"z":%.7g,'
            '"w":%.7g}}' % (s, n, par, ch, p[0], p[1], p[2], q[1], q[2], q[3], q[0])
            for par, ch, p, q in frames
        ]
        self._add("/tf", t_ns, '{"transforms":[' + ",".join(items) + "]}")

    def task_state(
        self,
        t_ns: int,
        drawing: bool,
        nib_force: float,
        nib_compression: float,
        extra: dict[str, float] | None = None,
    ) -> None:
        """``/task/state``: marker down, nib force [N], nib compression [m], other tasks' numbers."""
        s, n = divmod(t_ns, 1_000_000_000)
        ex = ",".join("%s:%.9g" % (json.dumps(k), v) for k, v in extra.items()) if extra else ""
        self._add(
            "/task/state",
            t_ns,
            '{"timestamp":{"sec":%d,"nsec":%d},"drawing":%s,"nib_force":%.9g,'
            '"nib_compression":%.9g,"extra":{%s}}'
            % (s, n, "true" if drawing else "false", nib_force, nib_compression, ex),
        )

    def plane_cut(
        self,
        t_ns: int,
        chip_thickness: float,
        f_parallel: float,
        f_normal: float,
        volume: float,
        mass: float,
        stall: bool,
    ) -> None:
        """``/plane/cut``: chip thickness [m], cutting forces [N], removed volume [m^3] and mass [kg]."""
        s, n = divmod(t_ns, 1_000_000_000)
        self._add(
            "/plane/cut",
            t_ns,
            '{"timestamp":{"sec":%d,"nsec":%d},"chip_thickness":%.9g,"f_parallel":%.9g,'
            '"f_normal":%.9g,"volume_removed":%.9g,"mass_removed":%.9g,"stall":%s}'
            % (s, n, chip_thickness, f_parallel, f_normal, volume, mass, "true" if stall else "false"),
        )

    def interval(self, start_ns: int, end_ns: int) -> None:
        """Metadata record ``iakt.interval``: the demonstration's task interval in log time [ns]."""
        if not 0 <= start_ns <= end_ns:
            raise ValueError(f"interval needs 0 <= start_ns <= end_ns, got {start_ns}, {end_ns}")
        self.w.add_metadata(META_INTERVAL, {"start_ns": str(int(start_ns)), "end_ns": str(int(end_ns))})

    def close(self, complete: bool, reason: str = "", t: float | None = None) -> Path:
        """Finish the file (always a valid MCAP) and move it to its final name."""
        if self.closed:
            return self.final_path
        self.w.add_metadata(
            META_STATUS,
            {
                "complete": json.dumps(complete),
                "reason": reason,
                "t": "" if t is None else f"{t:.6f}",
            },
        )
        self.w.finish()
        self._fh.flush()
        os.fsync(self._fh.fileno())
        self._fh.close()
        self.closed = True
        target = (
            self.final_path
            if complete
            else self.final_path.with_name(self.final_path.name.removesuffix(".mcap") + ".incomplete.mcap")
        )
        os.replace(self.part_path, target)
        self.final_path = target
        return target


def write_json_atomic(path: Path, obj: Any) -> None:
    """Write JSON via a temporary file and an atomic rename; NaN and infinities become ``null``
    (strict JSON has no literal for them)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(path.name + ".part")
    tmp.write_text(json.dumps(_strict(obj), indent=2, allow_nan=False))
    os.replace(tmp, path)


def _strict(o: Any) -> Any:
    """``o`` with numpy values as Python ones and every non-finite float as ``None``."""
    if isinstance(o, dict):
        return {k: _strict(v) for k, v in o.items()}
    if isinstance(o, list | tuple):
        return [_strict(v) for v in o]
    if isinstance(o, np.ndarray | np.generic):
        return _strict(o.tolist())
    if isinstance(o, float) and not np.isfinite(o):
        return None
    return o
