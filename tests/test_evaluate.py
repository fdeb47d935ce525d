"""iakt evaluate: RMSE after alignment against a known warp, groups and tests, bad input."""

from __future__ import annotations

import json

import numpy as np
import pytest
from scipy import stats

from iakt_cli.experiments.evaluate import evaluate, group_test
from iakt_cli.recordings import Demo, write_csv


def curve(s):
    return np.stack(
        [0.55 + 0.05 * np.cos(2 * np.pi * s), 0.05 * np.sin(4 * np.pi * s), 0.0022 + 0 * s], axis=1
    )


def write(path, t, s, extra=None):
    P = curve(s)
    cols, V = ["x", "y", "z", "fz"], np.column_stack([P, 2.0 + np.sin(2 * np.pi * s)])
    if extra is not None:
        cols, V = cols + ["contact"], np.column_stack([V, extra])
    write_csv(path, Demo(str(path), t, cols, V))
    return path


def test_time_warped_copy_aligned_rmse_near_zero(tmp_path):
    t = np.arange(2000) * 0.001
    ref = write(tmp_path / "ref.csv", t, t / t[-1])
    warped = write(tmp_path / "w.csv", t, (t / t[-1]) ** 1.5)  # same path, different timing
    r = evaluate([warped], "0.5,-0.05,0;0.5,0.05,0;0.6,0.05,0", ref)
    rm = r["logs"][0]["rmse"]
    assert rm["aligned"]["position_m"] < 1e-3 * 0.1  # < 0.1 mm: only resolution remains
    assert rm["unaligned"]["position_m"] > 0.01
    assert rm["aligned"]["fz_N"] < 0.01 < rm["unaligned"]["fz_N"]


def test_contact_column_selects_samples(tmp_path):
    t = np.arange(1000) * 0.001
    s = t / t[-1]
    contact = (s < 0.5).astype(float)
    p = write(tmp_path / "c.csv", t, s, contact)
    r = evaluate([p], "0.5,-0.05,0;0.5,0.05,0;0.6,0.05,0")
    assert r["logs"][0]["template_distance_mm"]["n"] == int(contact.sum())
    q = write(tmp_path / "none.csv", t, s, np.zeros_like(s))
    with pytest.raises(Exception, match="no samples in contact"):
        evaluate([q], "0.5,-0.05,0;0.5,0.05,0;0.6,0.05,0")


def member(v, key):
    return {"path": str(v), "key": key, "value": v}


def test_group_tests_choose_wilcoxon_when_paired_and_mannwhitney_otherwise():
    a = [member(v, (1, k)) for k, v in enumerate([1.0, 2.0, 3.0, 4.0, 5.5], 1)]
    b = [member(v, (1, k)) for k, v in enumerate([1.4, 2.6, 3.1, 4.9, 6.0], 1)]
    r = group_test({"A": a, "B": b}, None)
    ref = stats.wilcoxon([m["value"] for m in a], [m["value"] for m in b])
    assert r["name"] == "wilcoxon" and r["paired"] and r["p_value"] == pytest.approx(ref.pvalue)
    c = [member(v, (2, k)) for k, v in enumerate([1.4, 2.6, 3.1, 4.9, 6.0], 1)]
    r = group_test({"A": a, "C": c}, None)
    ref = stats.mannwhitneyu([m["value"] for m in a], [m["value"] for m in c])
    assert r["name"] == "mannwhitneyu" and r["p_value"] == pytest.approx(ref.pvalue)
    with pytest.raises(Exception, match="cannot be paired"):
        group_test({"A": a, "C": c}, True)


def test_evaluate_cli_json_groups_and_errors(cli, tmp_path):
    t = np.arange(800) * 0.001
    for g, amp in (("a", 1.0), ("b", 1.3)):
        for k in range(3):
            s = (t / t[-1]) ** (1 + 0.1 * k)
            P = curve(s)
            P[:, 0] = 0.55 + (P[:, 0] - 0.55) * amp
            write_csv(tmp_path / f"{g}{k}.csv", Demo("m", t, ["x", "y", "z"], P))
    tmpl = "0.5,-0.05,0;0.5,0.05,0;0.6,0.05,0;0.6,-0.05,0"
    code, out, err = cli(
        "evaluate",
        "--template",
        tmpl,
        "--group",
        f"A={tmp_path}/a*.csv",
        "--group",
        f"B={tmp_path}/b*.csv",
        "--json",
        "--csv",
        str(tmp_path / "o.csv"),
    )
    assert code == 0, err
    res = json.loads(out)
    assert set(res["groups"]) == {"A", "B", "test"} and res["groups"]["test"]["name"] == "mannwhitneyu"
    assert len(res["logs"]) == 6 and (tmp_path / "o.csv").exists()
    for args, expect in [
        (["--group", f"A={tmp_path}/a0.csv", "--group", f"B={tmp_path}/b*.csv"], "at least 2"),
        ([str(tmp_path / "a0.csv")], "no template"),
        ([str(tmp_path / "a0.csv"), "--template", "1,2"], "--template"),
        ([str(tmp_path / "missing.mcap"), "--template", tmpl], "no such file"),
        (["--group", "nonsense"], "NAME=GLOB"),
    ]:
        code, _, err = cli("evaluate", *args)
        assert code == 2 and len(err.strip().splitlines()) == 1 and expect in err, err


def test_pair_key_from_teach_or_replication_metadata():
    from iakt_cli.experiments.evaluate import pair_key

    demo = Demo(
        "d",
        np.arange(2.0),
        ["x", "y", "z"],
        np.zeros((2, 3)),
        {"seed": 7, "config": {"human": {"participant": 3}}},
    )
    assert pair_key(demo) == (7, 3)
    rep = Demo(
        "r",
        np.arange(2.0),
        ["x", "y", "z"],
        np.zeros((2, 3)),
        {"seed": 7, "config": {"stiffness": 4000}, "teach_config": {"human": {"participant": 4}}},
    )
    assert pair_key(rep) == (7, 4)
    assert pair_key(Demo("c", np.arange(2.0), ["x", "y", "z"], np.zeros((2, 3)))) is None
