"""``make bench``: every benchmark, each printing its ratio against the named peer in the same run."""

from __future__ import annotations

import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

import iakt_cli  # noqa: E402, F401  # isort: skip  (first, as `iakt` imports it: numba.s cache)
import bench_dmp  # noqa: E402
import bench_dtw  # noqa: E402
import bench_evaluate  # noqa: E402
import bench_logging  # noqa: E402
import bench_planing  # noqa: E402
import bench_teach  # noqa: E402

if __name__ == "__main__":
    for name, mod in (
        ("teach", bench_teach),
        ("planing", bench_planing),
        ("logging", bench_logging),
        ("dtw", bench_dtw),
        ("dmp", bench_dmp),
        ("evaluate", bench_evaluate),
    ):
        print(f"== {name} ==")
        mod.main()
        print()
