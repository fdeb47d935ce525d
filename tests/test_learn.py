"""``iakt learn``: which demonstrations it uses (and says so), and what a short recording needs."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from iakt_cli.recordings import Demo, write_csv


def recording(path: Path, n: int, amp: float) -> Path:
    """A 1-D sweep of ``n`` samples at 100 Hz whose amplitude ``amp`` [m] marks the file."""
    t = np.arange(n) / 100.0
    s = t / t[-1]
    x = 0.5 + amp * (10 * s**3 - 15 * s**4 + 6 * s**5)
    write_csv(path, Demo("rec", t, ["x", "y", "z"], np.column_stack([x, np.zeros(n), np.full(n, 0.2)])))
    return path


def one_line(err: str) -> str:
    lines = [ln for ln in err.strip().splitlines() if ln]
    assert len(lines) == 1 and "Traceback" not in err, err
    return lines[0]


def learn_cli(cli, files, out, *extra):
    return cli("learn", *map(str, files), "--out", str(out), "--n-weights", "50", "--no-align", *extra)


def test_default_keeps_the_last_three_and_names_them(cli, tmp_path):
    files = [recording(tmp_path / f"d{i}.csv", 120, 0.1 * (i + 1)) for i in range(7)]
    code, out, err = learn_cli(cli, files, tmp_path / "m.json")
    assert code == 0, err
    text = " ".join(out.split())
    used = [str(f) for f in files[-3:]]
    assert all(u in text for u in used) and str(files[3]) not in text
    assert "last 3 of 7" in text and "--last all" in text
    m = json.loads((tmp_path / "m.json").read_text())
    assert [s["path"] for s in m["sources"]] == used
    # the model is the mean of those three: goal 0.5 + mean amplitude (0.5 + 0.6 + 0.7) / 3
    assert abs(m["goal"][0] - 1.1) < 1e-12


def test_last_all_and_last_zero_use_every_one(cli, tmp_path):
    files = [recording(tmp_path / f"d{i}.csv", 120, 0.1 * (i + 1)) for i in range(5)]
    for arg in ("all", "0"):
        code, out, err = learn_cli(cli, files, tmp_path / f"m_{arg}.json", "--last", arg)
        assert code == 0, err
        text = " ".join(out.split())
        assert all(str(f) in text for f in files) and "all 5" in text
        m = json.loads((tmp_path / f"m_{arg}.json").read_text())
        assert len(m["sources"]) == 5
        assert abs(m["goal"][0] - (0.5 + 0.3)) < 1e-12  # mean amplitude (0.1 + ... + 0.5) / 5


def test_bad_last_is_one_line_and_writes_nothing(cli, tmp_path):
    files = [recording(tmp_path / "d.csv", 120, 0.1)]
    for bad in ("x", "-1", "2.5"):
        code, _, err = learn_cli(cli, files, tmp_path / "m.json", "--last", bad)
        assert code == 2 and "--last" in one_line(err), err
    assert not (tmp_path / "m.json").exists()


def test_a_recording_shorter_than_the_basis_count_names_n_weights(cli, tmp_path):
    short = recording(tmp_path / "short.csv", 80, 0.1)
    code, _, err = cli("learn", str(short), "--out", str(tmp_path / "m.json"))  # default 500
    line = one_line(err)
    assert code == 2 and "--n-weights 80" in line and "short.csv" in line and "80 samples" in line
    assert not (tmp_path / "m.json").exists()
    code, _, err = cli("learn", str(short), "--out", str(tmp_path / "m.json"), "--n-weights", "80")
    assert code == 0, err  # the largest count the message names is accepted
