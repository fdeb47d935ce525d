"""Demonstrations as named columns: reading MCAP logs (the topic contract; the decoding lives in
:mod:`iakt_cli.mcap_read`), ROS 2 bags (:mod:`iakt_cli.ros2`) and CSV recordings, writing them
back. Used by align, learn and evaluate on simulated and outside data alike."""

from __future__ import annotations

import copy
import zlib
from collections import OrderedDict
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from contextvars import ContextVar
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from iakt_cli import mcap_read, ros2
from iakt_cli.atomic import atomic_path
from iakt_cli.checks import DURATION_MAX_S, special_file
from iakt_cli.contract import FORCE_COLS, POSE_COLS, QUAT_COLS, TORQUE_COLS
from iakt_cli.errors import EmptyLogError, InputFileError, UsageError
from iakt_cli.logs import McapLog
from iakt_cli.mcap_read import BagTopics
from iakt_cli.tasks.base import TASK_STATE, log_task_state


@dataclass
class Demo:
    """A recorded demonstration: time ``t (n,)`` [s] and named columns ``values (n, c)``.

    Columns ``x, y, z`` [m] are always present; ``qw..qz``, ``fx..fz`` [N], ``tx..tz`` [Nm],
    ``contact`` (0/1), ``drawing`` (0/1), ``nib_force`` [N] and any other columns are optional
    and carried along. From MCAP, ``metadata["interval"] = (start, end)`` [s] on ``t``'s time
    base when the log marks the task interval.
    """

    path: str
    t: NDArray[np.float64]
    columns: list[str]
    values: NDArray[np.float64]
    metadata: dict[str, Any] = field(default_factory=dict)
    source: str = "csv"

    def col(self, name: str) -> NDArray[np.float64]:
        return self.values[:, self.columns.index(name)]

    def cols(self, names: tuple[str, ...]) -> NDArray[np.float64] | None:
        if not all(n in self.columns for n in names):
            return None
        return self.values[:, [self.columns.index(n) for n in names]]

    @property
    def positions(self) -> NDArray[np.float64]:
        P = self.cols(POSE_COLS)
        assert P is not None
        return P

    def quat_slice(self) -> tuple[int, int] | None:
        if all(n in self.columns for n in QUAT_COLS):
            i = self.columns.index("qw")
            if self.columns[i : i + 4] == list(QUAT_COLS):
                return (i, i + 4)
        return None


@dataclass(frozen=True)
class ReadPolicy:
    """How :func:`read_demo` treats a truncated MCAP log: refuse it (``strict``) or read what
    it holds and tell ``on_note`` one line about it; ``topics``: what it reads of a ROS 2 bag."""

    strict: bool = False
    on_note: Callable[[str], None] | None = None
    topics: BagTopics | None = None


_DEFAULT_POLICY = ReadPolicy()
_POLICY: ContextVar[ReadPolicy] = ContextVar("iakt_read_policy")


@contextmanager
def read_policy(
    strict: bool, on_note: Callable[[str], None] | None = None, topics: BagTopics | None = None
) -> Iterator[None]:
    """Within the block, :func:`read_demo` calls without ``strict``/``on_note``/``topics`` use
    these."""
    token = _POLICY.set(ReadPolicy(strict, on_note, topics))
    try:
        yield
    finally:
        _POLICY.reset(token)


TOPIC_OPTIONS = ("--pose-topic", "--wrench-topic")  # the options BagTopics' fields come from


def check_topics_apply(topics: BagTopics, inputs: tuple[Path, ...]) -> None:
    """Refuse topic options given for ``inputs`` that are all CSV recordings (columns, not
    topics: the options would do nothing); among MCAP recordings or bags a CSV one (a reference,
    say) is read as it is."""
    given = [f"{o} {v}" for o, v in zip(TOPIC_OPTIONS, topics, strict=True) if v is not None]
    if given and inputs and all(Path(i).suffix.lower() == ".csv" for i in inputs):
        what = "input is a CSV recording" if len(inputs) == 1 else "inputs are CSV recordings"
        raise UsageError(
            f"{', '.join(given)}: the {what}, with columns, not topics (the option is for MCAP "
            "recordings and ROS 2 bags)"
        )


def bag_topics() -> BagTopics | None:
    """The ROS 2 bag topics of the enclosing :func:`read_policy` (for a worker process's reads)."""
    return _POLICY.get(_DEFAULT_POLICY).topics


# MCAP logs decoded in this process, by path and content (size and CRC-32 of the bytes): a
# procedure that learns from its last demonstrations after each one (IAKT) reads each log
# several times. Each read returns its own copy; a changed file is read again.
READ_CACHE = 8
_READ: OrderedDict[tuple[Any, ...], Demo] = OrderedDict()


def read_batch(paths: list[Path]) -> list[Demo]:
    """:func:`read_demo` of each path, leaving out a log its run marked incomplete before it
    recorded a path (:class:`~iakt_cli.errors.EmptyLogError`) with a note; with the policy's
    ``strict`` it is refused."""
    pol = _POLICY.get(_DEFAULT_POLICY)
    out = []
    for p in paths:
        try:
            out.append(read_demo(p))
        except EmptyLogError as exc:
            if pol.strict:
                raise
            if pol.on_note is not None:
                pol.on_note(f"{exc}; left out")
    return out


def read_demo(
    path: str | Path,
    strict: bool | None = None,
    on_note: Callable[[str], None] | None = None,
    topics: BagTopics | None = None,
) -> Demo:
    """Read an MCAP log (topic contract; or another tool's, its pose and wrench from ``topics``),
    a ROS 2 bag (:mod:`iakt_cli.ros2`: its ``topics``) or a CSV recording (no topics);
    :class:`InputFileError` on failure.

    A truncated MCAP log (no footer: a ``.part`` left by a killed run, a cut copy) is read up to
    its last complete chunk; ``metadata["recovered"]`` then says how many messages, and
    ``on_note`` gets one line. With ``strict`` it is refused. All three default to the enclosing
    :func:`read_policy`.
    """
    pol = _POLICY.get(_DEFAULT_POLICY)
    strict = pol.strict if strict is None else strict
    on_note = pol.on_note if on_note is None else on_note
    topics = pol.topics if topics is None else topics
    p = Path(path)
    if not p.exists():
        raise InputFileError(f"{p}: no such file")
    if why := special_file(p):
        raise InputFileError(f"{p}: {why}")
    if ros2.is_bag(p):
        dec = ros2.read_bag(p, topics)
        mcap_read.check_status(p, dec.metadata, bool(strict), on_note)
        return _plausible(Demo(str(p), dec.t, dec.columns, dec.values, dec.metadata, "ros2"))
    if p.is_dir():
        raise InputFileError(
            f"{p}: is a directory, not a recording (a ROS 2 bag directory holds metadata.yaml)"
        )
    suffixes = [x.lower() for x in p.suffixes[-2:]]
    if suffixes[-1:] == [".mcap"] or suffixes == [".mcap", ".part"]:
        raw = mcap_read.read_bytes(p)
        key = (str(p.resolve()), len(raw), zlib.crc32(raw), bool(strict), topics)
        kept = _READ.get(key)
        if kept is not None:
            _READ.move_to_end(key)
            return copy.deepcopy(kept)
        notes: list[str] = []

        def note(n: str) -> None:
            notes.append(n)
            if on_note is not None:
                on_note(n)

        dec = mcap_read.read_mcap_demo(p, strict, note, raw, topics)
        demo = _plausible(Demo(str(p), dec.t, dec.columns, dec.values, dec.metadata, "mcap"))
        if not notes:  # a log read without remarks is kept (a note is said again on every read)
            _READ[key] = copy.deepcopy(demo)
            while len(_READ) > READ_CACHE:
                _READ.popitem(last=False)
        return demo
    if p.suffix.lower() == ".csv":
        return _plausible(_read_csv(p))
    raise InputFileError(
        f"{p}: unknown file type {p.suffix!r}; valid: .mcap, .mcap.part, .csv, a ROS 2 bag (.db3, .mcap, "
        "or its directory)"
    )


# Bounds no recording of a robot arm's tool reaches (est.): a value beyond them is a unit or
# export error, and arithmetic on it overflows.
POSITION_MAX_M = 100.0
FORCE_MAX_N = 1e5
TORQUE_MAX_NM = 1e4


VALUE_BOUNDS: dict[str, tuple[float, str]] = {
    **{c: (POSITION_MAX_M, "m") for c in POSE_COLS},
    **{c: (FORCE_MAX_N, "N") for c in FORCE_COLS},
    **{c: (TORQUE_MAX_NM, "Nm") for c in TORQUE_COLS},
}


def beyond_bounds(columns: list[str] | tuple[str, ...], V: NDArray[np.float64]) -> tuple[str, int] | None:
    """The first column of ``V (n, c)`` named in :data:`VALUE_BOUNDS` with a value beyond its
    bound or not finite, and that value's row; None when all are within."""
    for c, (bound, _unit) in VALUE_BOUNDS.items():
        if c in columns:
            ok = np.abs(V[:, list(columns).index(c)]) <= bound  # NaN fails too
            if not ok.all():
                return c, int(np.argmin(ok))
    return None


def _plausible(d: Demo) -> Demo:
    """``d``, or :class:`InputFileError` naming the first column and time beyond its bound, or a
    time axis longer than :data:`~iakt_cli.checks.DURATION_MAX_S`."""
    span = float(d.t[-1] - d.t[0]) if len(d.t) else 0.0
    if not span <= DURATION_MAX_S:
        raise InputFileError(
            f"{d.path}: its time axis spans {span:.3g} s, more than the {DURATION_MAX_S:g} s any "
            "demonstration takes; check the unit of its time column or stamps (seconds expected)"
        )
    bad = beyond_bounds(d.columns, d.values)
    if bad is not None:
        c, i = bad
        bound, unit = VALUE_BOUNDS[c]
        raise InputFileError(
            f"{d.path}: {c} = {d.col(c)[i]:.3g} {unit} at t = {d.t[i]:.6g} s is beyond any "
            f"arm's reach ({bound:g} {unit}); check the file's units"
        )
    return d


FLAG_COLS = ("contact", "drawing")  # a recording's 0/1 columns (Demo)


def _read_csv(p: Path) -> Demo:
    import pandas as pd

    try:
        df = pd.read_csv(p.absolute())  # absolute: pandas reads a leading "~" as the home directory
    except Exception as exc:
        raise InputFileError(f"{p}: cannot read as CSV ({exc.__class__.__name__})") from None
    missing = [c for c in ("t", *POSE_COLS) if c not in df.columns]
    if missing:
        raise InputFileError(f"{p}: missing column(s) {', '.join(missing)}; expected t,x,y,z,...")
    try:
        V = df.to_numpy(dtype=np.float64)
    except ValueError:
        raise InputFileError(f"{p}: non-numeric values") from None
    if not np.all(np.isfinite(V)):
        r = int(np.argwhere(~np.isfinite(V))[0, 0])
        raise InputFileError(f"{p}: NaN or inf in row {r + 2}")
    if len(V) < 2:
        raise InputFileError(f"{p}: needs at least 2 samples, has {len(V)}")
    cols = [str(c) for c in df.columns]
    ti = cols.index("t")
    t = V[:, ti]
    if np.any(np.diff(t) <= 0):
        raise InputFileError(f"{p}: time column t must increase strictly")
    for flag in FLAG_COLS:  # 0/1 signals: another value is no state of the robot's
        if flag in cols:
            c = V[:, cols.index(flag)]
            bad = np.flatnonzero((c != 0.0) & (c != 1.0))
            if bad.size:
                r = int(bad[0])
                raise InputFileError(f"{p}: {flag} = {c[r]:g} in row {r + 2}; {flag} is 0 or 1")
    keep = [i for i in range(len(cols)) if i != ti]
    return Demo(str(p), t, [cols[i] for i in keep], V[:, keep], {}, "csv")


def write_csv(path: Path, demo: Demo) -> None:
    """Write ``t`` plus every column at full double precision (round-trips exactly)."""
    import pandas as pd

    df = pd.DataFrame(demo.values, columns=demo.columns)
    df.insert(0, "t", demo.t)
    with atomic_path(path) as tmp:
        df.to_csv(tmp, index=False, float_format="%.17g")


def write_demo_mcap(path: Path, demo: Demo, metadata: dict[str, Any]) -> None:
    """Write a demonstration (e.g. an aligned one) back as MCAP with the contract's topics."""
    F = demo.cols(FORCE_COLS)
    # the marker's pen-down signal travels with its samples (coverage reads it, not the contact)
    has_c, has_d = "contact" in demo.columns, "drawing" in demo.columns
    wanted = (("/ft/wrench", F is not None), ("/controller/state", has_c), (TASK_STATE.name, has_d))
    topics = ["/tcp/pose", *(topic for topic, on in wanted if on)]
    log = McapLog(path, metadata, topics)
    try:
        Q, T = demo.cols(QUAT_COLS), demo.cols(TORQUE_COLS)
        z6 = np.zeros(6)
        for i, t in enumerate(demo.t):
            tn = int(round(t * 1e9))
            log.pose("/tcp/pose", tn, demo.positions[i], Q[i] if Q is not None else np.array([1.0, 0, 0, 0]))
            if F is not None:
                log.wrench("/ft/wrench", tn, np.r_[F[i], T[i] if T is not None else np.zeros(3)])
            if has_c:
                log.controller(tn, "recorded", z6, z6, z6, bool(demo.col("contact")[i] > 0.5))
            if has_d:
                nib = float(demo.col("nib_force")[i]) if "nib_force" in demo.columns else 0.0
                log_task_state(log, tn, bool(demo.col("drawing")[i] > 0.5), nib, 0.0)
    except BaseException:
        log.close(False, "interrupted while writing")
        raise
    log.close(True)


def task_interval(d: Demo) -> tuple[Demo, list[float] | None]:
    """``d`` cut to the task interval its log marks (``metadata["interval"]``, [s] on ``d.t``),
    and that interval; ``d`` itself and None when it marks none or one holding < 2 samples."""
    iv = d.metadata.get("interval")
    if iv is None:
        return d, None
    a, b = float(iv[0]), float(iv[1])
    keep = (d.t >= a - 1e-9) & (d.t <= b + 1e-9)
    if keep.sum() < 2:
        return d, None
    return replace(d, t=d.t[keep], values=d.values[keep]), [a, b]
