"""Write data/iakt_expert_demo_0{1,2,3}.csv from a teach run's first three logs, as a real robot's
recording would look: the demonstration's task interval only, resampled to 100 Hz.

    iakt teach --mode iakt --demos 5 --seed 1 --out runs/example
    python experiments/export_example_data.py runs/example data
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np

from iakt_cli.procedures.align import cut_to_interval
from iakt_cli.recordings import Demo, read_demo, write_csv
from iakt_cli.resample import resample

RATE_HZ = 100.0
KEEP = ("x", "y", "z", "qw", "qx", "qy", "qz", "fx", "fy", "fz", "tx", "ty", "tz", "contact")


def export(src: Path, dst: Path) -> None:
    d = cut_to_interval(read_demo(src))
    cols = [c for c in KEEP if c in d.columns]
    t = np.arange(0.0, d.t[-1] + 1e-9, 1.0 / RATE_HZ)
    V = resample(d.t, d.cols(tuple(cols)), t)
    if "contact" in cols:
        j = cols.index("contact")
        V[:, j] = np.round(V[:, j])
    write_csv(dst, Demo(dst, t, list(cols), V, {}, "csv"))


if __name__ == "__main__":
    run, out = Path(sys.argv[1]), Path(sys.argv[2])
    for i in (1, 2, 3):
        export(run / f"demo_{i:02d}.mcap", out / f"iakt_expert_demo_{i:02d}.csv")
