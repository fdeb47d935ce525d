"""iakt evaluate: RMSE after alignment against a known warp, groups and tests, bad input."""

from __future__ import annotations

import json

import numpy as np
import pytest
from scipy import stats

from iakt_cli.config import EvaluateConfig
from iakt_cli.procedures import evaluate as ev
from iakt_cli.procedures.evaluate import group_test
from iakt_cli.recordings import Demo, write_csv
from iakt_cli.tasks.base import log_task_state


def evaluate(logs, template="square", reference=None, group_specs=(), **kw):
    """``iakt evaluate``'s result as its JSON shows it."""
    cfg = EvaluateConfig(tuple(logs), template, reference, tuple(group_specs), **kw)
    return ev.evaluate(cfg).to_dict()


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


def test_contact_column_selects_samples_of_the_old_metric_and_no_contact_is_a_note(tmp_path):
    """The earlier in-contact mean keeps only contact samples (now under its own name); a log
    with no contact at all gets a note instead of aborting the batch."""
    t = np.arange(1000) * 0.001
    s = t / t[-1]
    contact = (s < 0.5).astype(float)
    p = write(tmp_path / "c.csv", t, s, contact)
    q = write(tmp_path / "none.csv", t, s, np.zeros_like(s))
    r = evaluate([p, q], "0.5,-0.05,0;0.5,0.05,0;0.6,0.05,0", workers=1)
    a, b = r["logs"]
    assert a["template_distance_contact_mm"]["n"] == int(contact.sum())
    assert a["template_distance_contact_mm"]["fraction"] == pytest.approx(contact.mean())
    assert "template_distance_contact_mm" not in b
    assert any("no samples in contact" in n for n in b["notes"])
    assert b["coverage"]["coverage"] == 0.0 and b["coverage"]["n_drawn"] == 0  # nothing drawn
    # the whole-path distance does not depend on contact: the same path, the same value
    assert a["template_distance_mm"]["mean"] == pytest.approx(b["template_distance_mm"]["mean"], abs=1e-12)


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
        ([str(tmp_path / "a0.csv"), "--template", "0,0,0;0,0,1;1,0,0"], "neighbours apart"),
        ([str(tmp_path / "a0.csv"), "--template", tmpl, "--workers", "0"], "--workers"),
        ([str(tmp_path / "a0.csv"), "--template", tmpl, "--radius", "nan"], "--radius"),
        ([str(tmp_path / "missing.mcap"), "--template", tmpl], "no such file"),
        (["--group", "nonsense"], "NAME=GLOB"),
    ]:
        code, _, err = cli("evaluate", *args)
        assert code == 2 and len(err.strip().splitlines()) == 1 and expect in err, err


def test_pair_key_from_teach_or_replication_metadata():
    from iakt_cli.procedures.evaluate import pair_key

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


SQ = np.array([[0.6, -0.05, 0.0], [0.5, -0.05, 0.0], [0.5, 0.05, 0.0], [0.6, 0.05, 0.0]])
SQ_SPEC = ";".join(",".join(f"{v:g}" for v in c) for c in SQ)


def square_log(path, gap_mm=0.0, offset_m=0.0, columns=("drawing", "contact"), n=4001):
    """The square's perimeter from corner 0 (t = 0 .. 4 s), moved ``offset_m`` in y; the marker is
    up (``drawing`` 0) for ``gap_mm`` from 150 mm along it, ``contact`` is 1 throughout."""
    s = np.linspace(0.0, 400.0, n)  # [mm] along the perimeter, a sample every 0.1 mm
    side = np.minimum((s // 100).astype(int), 3)
    u = (s - 100 * side)[:, None] / 100
    P = SQ[side] + u * (SQ[(side + 1) % 4] - SQ[side])
    P[:, 1] += offset_m
    cols, V = ["x", "y", "z"], P
    if "drawing" in columns:
        cols, V = cols + ["drawing"], np.column_stack([V, ~((s > 150) & (s < 150 + gap_mm))])
    if "contact" in columns:
        cols, V = cols + ["contact"], np.column_stack([V, np.ones(n)])
    write_csv(path, Demo(str(path), s / 100, cols, V.astype(float)))
    return path


def test_coverage_uses_drawing_over_contact_and_says_when_there_is_no_pen_signal(tmp_path):
    a = square_log(tmp_path / "a.csv", gap_mm=20.0)
    b = square_log(tmp_path / "b.csv", gap_mm=20.0, columns=("contact",))
    c = square_log(tmp_path / "c.csv", gap_mm=20.0, columns=())
    ra, rb, rc = evaluate([a, b, c], SQ_SPEC, workers=1)["logs"]
    assert ra["pen_signal"] == "drawing" and ra["coverage"]["coverage"] == pytest.approx(380 / 400, abs=1e-9)
    assert ra["coverage"]["not_drawn_mm"] == pytest.approx(20.0, abs=1e-9)
    assert rb["pen_signal"] == "contact" and rb["coverage"]["coverage"] == pytest.approx(1.0, abs=1e-9)
    assert rc["pen_signal"] is None and "coverage" not in rc
    assert any("no pen-down signal" in n for n in rc["notes"])
    for r in (ra, rb, rc):  # on the template: distance 0 whatever the pen signal
        assert r["template_distance_mm"]["mean"] == pytest.approx(0.0, abs=1e-12)


def test_reference_rmse_for_a_log_without_template(tmp_path):
    """No template anywhere: the RMSE is still reported (a 3 mm shifted copy on the same timing
    has an unaligned RMSE of exactly 3 mm; alignment can only lower it) with a note."""
    ref = square_log(tmp_path / "ref.csv", columns=())
    shifted = square_log(tmp_path / "s.csv", offset_m=0.003, columns=())
    (log,) = evaluate([shifted], "square", ref, workers=1)["logs"]
    assert "template_distance_mm" not in log and any("no template" in n for n in log["notes"])
    assert log["rmse"]["unaligned"]["position_m"] == pytest.approx(0.003, abs=1e-12)
    assert log["rmse"]["aligned"]["position_m"] <= 0.003 + 1e-12


def test_parallel_evaluation_keeps_input_order_and_bytes(tmp_path):
    paths = [square_log(tmp_path / f"g{k}.csv", gap_mm=5.0 * k) for k in (3, 0, 2, 1)]
    one = ev.evaluate(EvaluateConfig(tuple(paths), SQ_SPEC, workers=1))
    two = ev.evaluate(EvaluateConfig(tuple(paths), SQ_SPEC, workers=2))
    assert [r.path for r in two.logs] == [str(p) for p in paths]
    assert one == two and ev.dumps(one) == ev.dumps(two)
    two = two.to_dict()
    got = [r["coverage"]["not_drawn_mm"] for r in two["logs"]]
    np.testing.assert_allclose(got, [15.0, 0.0, 10.0, 5.0], atol=1e-9)


def test_group_test_on_a_chosen_metric(tmp_path):
    """--metric coverage compares the logs' coverages, known exactly from their gaps."""
    gaps = {"a": (4.0, 8.0, 12.0), "b": (16.0, 24.0, 32.0)}
    for g, gs in gaps.items():
        for k, gap in enumerate(gs):
            square_log(tmp_path / f"{g}{k}.csv", gap_mm=gap)
    r = evaluate(
        [],
        SQ_SPEC,
        group_specs=[f"A={tmp_path}/a*.csv", f"B={tmp_path}/b*.csv"],
        metric="coverage",
        workers=1,
    )
    cov = {g: [1 - x / 400 for x in gs] for g, gs in gaps.items()}
    ref = stats.mannwhitneyu(cov["a"], cov["b"], alternative="two-sided")
    assert r["groups"]["test"]["metric"] == "coverage"
    assert r["groups"]["test"]["p_value"] == pytest.approx(ref.pvalue)
    assert r["groups"]["A"]["mean"] == pytest.approx(np.mean(cov["a"]), abs=1e-9)
    with pytest.raises(Exception, match="unknown --metric"):
        EvaluateConfig((), SQ_SPEC, groups=(f"A={tmp_path}/a*.csv",), metric="nope")


def test_evaluate_cli_shows_only_what_applies(cli, tmp_path):
    ref = square_log(tmp_path / "ref.csv", columns=())
    log = square_log(tmp_path / "s.csv", offset_m=0.003, columns=())
    code, out, err = cli("evaluate", str(log), "--reference", str(ref), "--workers", "1")
    assert code == 0, err
    assert "nan" not in out.lower() and "dist" not in out and "cover" not in out
    assert "RMSE against" in out and "note:" in err and "no template" in err
    code, out, err = cli(
        "evaluate",
        str(square_log(tmp_path / "d.csv", gap_mm=20.0)),
        "--template",
        SQ_SPEC,
        "--csv",
        str(tmp_path / "o.csv"),
    )
    assert code == 0, err
    assert "cover" in out and "0.950" in out and "nan" not in out.lower()
    import pandas as pd

    row = pd.read_csv(tmp_path / "o.csv").iloc[0]
    assert row["coverage"] == pytest.approx(0.95, abs=1e-9) and row["not_drawn_mm"] == pytest.approx(20.0)
    code, _, err = cli("evaluate", str(log), "--template", SQ_SPEC, "--csv", str(tmp_path))
    assert code == 2 and "is a directory" in err and len(err.strip().splitlines()) == 1


def test_mcap_log_drawing_from_task_state_and_its_task_interval(tmp_path):
    """A log of the square whose /task/state lifts the marker on side 4 while /controller/state
    says contact throughout, and which goes on 30 mm off the template after its task interval:
    coverage 0.75 from drawing, distance 0 on the interval, the samples outside it reported."""
    from iakt_cli.logs import McapLog

    s = np.linspace(0.0, 400.0, 4001)
    side = np.minimum((s // 100).astype(int), 3)
    P = SQ[side] + ((s - 100 * side)[:, None] / 100) * (SQ[(side + 1) % 4] - SQ[side])
    after = SQ[0] + np.linspace(0.0, 0.03, 200)[:, None] * np.array([1.0, 0.0, 0.0])
    P = np.vstack([P, after[1:]])
    dt = 1_000_000  # 1 ms
    z6 = np.zeros(6)
    path = tmp_path / "sq.mcap"
    with McapLog(path, {"template": SQ.tolist()}, extra_topics=("/task/state",)) as log:
        for i, p in enumerate(P):
            log.pose("/tcp/pose", i * dt, p, np.array([1.0, 0, 0, 0]))
            log.controller(i * dt, "gravity", z6, z6, z6, True)
            log_task_state(log, i * dt, bool(i < 4001 and s[i] <= 300 + 1e-9), 2.0, 0.0)
        log.interval(0, 4000 * dt)
    (r,) = evaluate([path], workers=1)["logs"]
    assert r["pen_signal"] == "drawing" and r["coverage"]["coverage"] == pytest.approx(0.75, abs=1e-9)
    assert r["samples"] == len(P) and r["samples_used"] == 4001
    assert r["interval_s"] == pytest.approx([0.0, 4.0])
    assert r["template_distance_mm"]["mean"] == pytest.approx(0.0, abs=1e-9)
    assert r["hausdorff_mm"]["path_to_template"] == pytest.approx(0.0, abs=1e-9)
