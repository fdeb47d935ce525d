"""What the CLI prints on stdout: its tables and its ``--json`` results (part of the CLI layer,
as rich is used here and in :mod:`iakt_cli.cli` only).

A table (:class:`Table`) is a rich table on a terminal wide enough for every cell whole, else (a
pipe, a file, a narrow terminal) a markdown table (:func:`markdown`): no number or name is ever
cut. ``--json`` prints one strict JSON object (:func:`print_json`); a command that fails after it
printed its result adds no second one (:func:`json_shown`).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

from rich.cells import cell_len
from rich.console import Console
from rich.segment import Segment
from rich.table import Table as RichTable
from rich.text import Text

# stdout: never wrapped by rich (a long path or line stays one line) and never read as markup
out_console = Console(soft_wrap=True, markup=False)
err_console = Console(stderr=True)
_JSON_SHOWN = [False]  # the command printed its --json result (a failure after it adds none)


def fmt(v: Any, nd: int = 2) -> str:
    """A table cell: a float with ``nd`` decimals, anything else as text."""
    if isinstance(v, float):
        return f"{v:.{nd}f}"
    return str(v)


@dataclass
class Table:
    """A table the CLI prints (:func:`show`): a title, column headers, rows of text; the first
    ``names`` columns hold names (left-justified), the others numbers (right-justified)."""

    title: str
    columns: tuple[str, ...]
    names: int = 0
    rows: list[tuple[str, ...]] = field(default_factory=list)

    def add_row(self, *cells: str) -> None:
        self.rows.append(cells)


def markdown(t: Table) -> str:
    """``t`` as its title and a markdown table, columns padded to their widest cell, nothing cut."""
    cells = [[c.replace("|", "\\|").replace("\n", "\\n") for c in row] for row in (t.columns, *t.rows)]
    widths = [max(3, *(len(row[i]) for row in cells)) for i in range(len(t.columns))]
    left = [i < t.names for i in range(len(widths))]

    def line(row: list[str]) -> str:
        padded = (c.ljust(w) if lf else c.rjust(w) for c, w, lf in zip(row, widths, left, strict=True))
        return "| " + " | ".join(padded) + " |"

    rule = line(
        [":" + "-" * (w - 1) if lf else "-" * (w - 1) + ":" for w, lf in zip(widths, left, strict=True)]
    )
    return "\n".join([t.title, "", line(cells[0]), rule, *map(line, cells[1:])])


def show(t: Table) -> None:
    """Print ``t`` on stdout: a rich table on a terminal wide enough for every cell and header
    word whole; else (a pipe, a file, a narrow terminal) :func:`markdown`."""
    if out_console.is_terminal:
        table = RichTable()
        for i, c in enumerate(t.columns):
            widest = max([cell_len(r[i]) for r in t.rows] + [cell_len(w) for w in c.split()])
            table.add_column(
                Text(c), justify="left" if i < t.names else "right", min_width=widest, overflow="fold"
            )
        for r in t.rows:
            table.add_row(*map(Text, r))
        lines = Segment.split_lines(out_console.render(table))
        if all(Segment.get_line_length(ln) <= out_console.width for ln in lines):
            out_console.print(Text(t.title, style="bold"))
            out_console.print(table)
            return
    out_console.print(markdown(t), highlight=False)


def print_json(obj: Any) -> None:
    """``obj`` on stdout as the strict JSON the result files hold (NaN as null)."""
    from iakt_cli.atomic import json_text

    print_json_text(json_text(obj))


def print_json_text(text: str) -> None:
    """A result already made JSON (``evaluate``'s own) on stdout, as :func:`print_json` does."""
    print(text, flush=True)
    _JSON_SHOWN[0] = True


def print_failure(message: str, code: int, kind: str) -> None:
    """A failed command's ``--json`` result: its status ("interrupted" or "failed"), the error's
    class ``kind`` and ``message``, the exit ``code``."""
    status = "interrupted" if code == 130 else "failed"
    print_json({"status": status, "error": kind, "message": message, "exit_code": code})


def json_shown() -> bool:
    """Whether the command printed its ``--json`` result."""
    return _JSON_SHOWN[0]


def new_command() -> None:
    """Forget an earlier command's ``--json`` result (one process may run several, as the tests do)."""
    _JSON_SHOWN[0] = False
