"""The figure files of ``iakt run``: which formats (``--figure-format``) and how they are written.

PNG at 300 dpi (its pHYs chunk says so), PDF and SVG as vector files. Matplotlib stamps PDFs with
a creation date and the producing software and gives SVG elements random ids; both are switched
off here (``metadata``, ``svg.hashsalt``), so the same figure gives the same bytes.
"""

from __future__ import annotations

from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

from iakt_cli.atomic import atomic_path
from iakt_cli.errors import InvalidChoiceError, UsageError

FORMATS = ("png", "pdf", "svg")
DPI = 300
# what each backend would stamp into the file besides the drawing
_METADATA: dict[str, dict[str, None]] = {
    "png": {"Software": None},
    "pdf": {"Creator": None, "Producer": None, "CreationDate": None},
    "svg": {"Creator": None, "Date": None},
}
# the style every figure is drawn and saved in (svg.hashsalt: the SVG ids from the drawing, not random)
STYLE: dict[str, Any] = {
    "svg.hashsalt": "iakt",
    "font.size": 8.0,
    "axes.titlesize": 9.0,
    "legend.fontsize": 7.0,
    "pdf.fonttype": 42,  # TrueType text in PDFs: selectable, and editable in a drawing program
    "svg.fonttype": "path",
}


def parse_formats(text: str) -> tuple[str, ...]:
    """``--figure-format``'s value: one format or a comma list (``png,pdf``), each once, in the
    order given. :class:`UsageError` naming the bad entry otherwise."""
    names = [s.strip().lower() for s in text.split(",")]
    if not text.strip() or any(not n for n in names):
        raise UsageError(f"--figure-format {text!r}: give png, pdf or svg, or a comma list of them")
    for n in names:
        if n not in FORMATS:
            raise InvalidChoiceError("--figure-format", n, FORMATS)
    return tuple(dict.fromkeys(names))


@contextmanager
def figure_style() -> Iterator[None]:
    """Draw and save inside this: the house style and the deterministic SVG ids."""
    import matplotlib

    style: Any = STYLE  # matplotlib types its keys as a closed set of literals
    with matplotlib.rc_context(style):
        yield


def save_figure(fig: Any, stem: Path, formats: tuple[str, ...]) -> list[Path]:
    """Write ``fig`` as ``stem.<format>`` for each format (atomically: a file is either whole or
    absent); returns the paths written."""
    written = []
    for fmt in formats:
        path = stem.with_name(f"{stem.name}.{fmt}")
        with atomic_path(path) as tmp:
            fig.savefig(tmp, format=fmt, dpi=DPI, metadata=_METADATA[fmt])
        written.append(path)
    return written
