"""``make reproduce-figures``: runs the experiments behind the README's findings and draws them.

Writes ``runs/figures/*.png`` from fresh runs in ``runs/figures/data`` (about 10 minutes on one
core). Every number in a figure comes from the logs and summaries of those runs.

1. ``squares.png`` — what the simulated expert draws: gravity compensation, VTD, and the IAKT
   demonstrations and replication (seed 1).
2. ``iakt_progress.png`` — template distance and hand work per IAKT demonstration (expert and
   six novices, schedule 2^(i-1) 100 N/m).
3. ``novice_cases.png`` — paper A's novice protocol: replication template distance of case A
   (gravity compensation, four demos, batch-learned) vs case B (IAKT 200/400/800 N/m), paired.
"""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from iakt_cli.recordings import read_demo  # noqa: E402

OUT = Path("runs/figures")
DATA = OUT / "data"
NOVICES = range(1, 7)


def iakt(*args: str) -> None:
    subprocess.run([sys.executable, "-m", "iakt_cli.cli", *args], check=True, stdout=subprocess.DEVNULL)


def run_all() -> None:
    iakt("teach", "--mode", "gravity", "--demos", "1", "--seed", "1", "--out", str(DATA / "gravity"))
    iakt("teach", "--mode", "vtd", "--demos", "1", "--seed", "1", "--out", str(DATA / "vtd"))
    iakt("teach", "--mode", "iakt", "--demos", "5", "--seed", "1", "--out", str(DATA / "iakt_expert"))
    for k in NOVICES:
        who = ["--demonstrator", "novice", "--participant", str(k), "--seed", "7"]
        iakt("teach", "--mode", "iakt", "--demos", "5", *who, "--out", str(DATA / f"iakt_n{k}"))
        iakt("teach", "--mode", "gravity", "--learn", "--demos", "4", *who, "--out", str(DATA / f"A_n{k}"))
        iakt(
            "teach",
            "--mode",
            "iakt",
            "--demos",
            "4",
            "--schedule",
            "200,400,800",
            *who,
            "--out",
            str(DATA / f"B_n{k}"),
        )


def square(ax: plt.Axes, log: Path, label: str, **kw: object) -> None:
    d = read_demo(log)
    P = d.positions
    ax.plot(P[:, 1] * 1e3, P[:, 0] * 1e3, label=label, lw=1, **kw)  # type: ignore[arg-type]


def fig_squares() -> None:
    fig, axs = plt.subplots(1, 3, figsize=(15, 5))
    tmpl = np.array(read_demo(DATA / "vtd/demo_01.mcap").metadata["template"]) * 1e3
    T = np.vstack([tmpl, tmpl[:1]])
    for ax in axs:
        ax.plot(T[:, 1], T[:, 0], "k--", lw=0.8, label="template")
        ax.set_aspect("equal")
        ax.invert_xaxis()
        ax.set_xlabel("y [mm]")
        ax.set_ylabel("x [mm]")
    square(axs[0], DATA / "gravity/demo_01.mcap", "gravity compensation")
    square(axs[0], DATA / "vtd/demo_01.mcap", "VTD (alpha = 2.5)")
    axs[0].set_title("one square, expert, seed 1")
    for i in range(1, 6):
        square(axs[1], DATA / f"iakt_expert/demo_{i:02d}.mcap", f"demo {i}")
    axs[1].set_title("IAKT demonstrations (expert)")
    square(axs[2], DATA / "iakt_expert/replication.mcap", "replication 4000 N/m")
    axs[2].set_title("IAKT replication (expert)")
    for ax in axs:
        ax.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(OUT / "squares.png", dpi=120)


def fig_progress() -> None:
    fig, axs = plt.subplots(1, 2, figsize=(11, 4))
    for run in ["iakt_expert", *[f"iakt_n{k}" for k in NOVICES]]:
        s = json.loads((DATA / run / "summary.json").read_text())
        d = s["demos"]
        i = np.arange(1, len(d) + 1)
        style = {"lw": 2.5, "color": "k"} if run == "iakt_expert" else {"lw": 1, "alpha": 0.7}
        axs[0].plot(i, [r["template_mean_mm"] for r in d], marker="o", label=run, **style)  # type: ignore[arg-type]
        axs[1].plot(i, [r["human_work_positive"] for r in d], marker="o", **style)  # type: ignore[arg-type]
    axs[0].set_ylabel("mean template distance [mm]")
    axs[1].set_ylabel("positive hand work [J]")
    for ax in axs:
        ax.set_xlabel("demonstration (1: free with VTD; then 200, 400, 800, 1600 N/m)")
    axs[0].legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(OUT / "iakt_progress.png", dpi=120)


def fig_cases() -> None:
    a = [
        json.loads((DATA / f"A_n{k}/summary.json").read_text())["replication"]["template_mean_mm"]
        for k in NOVICES
    ]
    b = [
        json.loads((DATA / f"B_n{k}/summary.json").read_text())["replication"]["template_mean_mm"]
        for k in NOVICES
    ]
    from scipy.stats import wilcoxon

    p = wilcoxon(a, b).pvalue
    fig, ax = plt.subplots(figsize=(5, 4))
    for x, y in zip(a, b, strict=True):
        ax.plot([0, 1], [x, y], "o-", color="0.5")
    ax.boxplot([a, b], positions=[0, 1], widths=0.3)
    ax.set_xticks([0, 1], ["A: gravity + batch", "B: IAKT 200/400/800"])
    ax.set_ylabel("replication template distance [mm]")
    ax.set_title(f"six simulated novices, Wilcoxon p = {p:.3f}")
    fig.tight_layout()
    fig.savefig(OUT / "novice_cases.png", dpi=120)


def main() -> None:
    OUT.mkdir(parents=True, exist_ok=True)
    if "--no-run" not in sys.argv:
        run_all()
    fig_squares()
    fig_progress()
    fig_cases()
    print(f"figures in {OUT}")


if __name__ == "__main__":
    main()
