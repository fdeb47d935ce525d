"""Atomic file writes: the one way iakt writes a result file.

A result is written to ``NAME.part`` beside its target, flushed to disk and renamed onto the
target in one step, so a reader sees either the previous file or the whole new one, never half a
file that looks complete. On an exception the ``.part`` is removed and the target is untouched.
(MCAP logs are the exception by design: they stay readable as ``.part`` while being written, see
``logs.McapLog``.)
"""

from __future__ import annotations

import json
import os
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

PART = ".part"


def part_path(path: Path) -> Path:
    """The temporary name ``NAME.part`` a result ``NAME`` is written under."""
    path = Path(path)
    return path.with_name(path.name + PART)


@contextmanager
def atomic_path(path: Path) -> Iterator[Path]:
    """Yield the ``.part`` path to write; on success fsync it and rename it onto ``path``."""
    path = Path(path)
    tmp = part_path(path.absolute())  # absolute: pandas reads a leading "~" as the home directory
    try:
        yield tmp
        with open(tmp, "rb+") as fh:
            os.fsync(fh.fileno())
        os.replace(tmp, path)
    except BaseException as exc:
        tmp.unlink(missing_ok=True)
        if isinstance(exc, OSError) and exc.filename is None:  # a write's error names no file
            exc.add_note(f"while writing {path}")
        raise


def write_text_atomic(path: Path, text: str) -> None:
    """``text`` into ``path`` atomically."""
    with atomic_path(path) as tmp:
        tmp.write_text(text)


def write_json_atomic(path: Path, obj: Any) -> None:
    """Strict JSON (NaN and infinities become ``null``) into ``path`` atomically; creates the
    parent directory."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    write_text_atomic(path, json_text(obj))


def json_text(obj: Any) -> str:
    """``obj`` as the strict, indented JSON :func:`write_json_atomic` writes."""
    return json.dumps(strict_json(obj), indent=2, allow_nan=False)


def strict_json(o: Any) -> Any:
    """``o`` with numpy values as Python ones and every non-finite float as ``None``."""
    import numpy as np

    if isinstance(o, dict):
        return {k: strict_json(v) for k, v in o.items()}
    if isinstance(o, list | tuple):
        return [strict_json(v) for v in o]
    if isinstance(o, np.ndarray | np.generic):
        return strict_json(o.tolist())
    if isinstance(o, float) and not np.isfinite(o):
        return None
    return o
