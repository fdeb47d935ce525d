"""One validation of the model file, on write and on read (issue 12, items 12 and 14)."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from test_cli import one_line_error, write_demo_csv

from iakt_cli.dmp import DMPParams, fit_dmp
from iakt_cli.errors import ModelFileError
from iakt_cli.model_file import load_model, save_model


@pytest.fixture(scope="module")
def good_model(tmp_path_factory) -> tuple[Path, Path, dict]:
    d = tmp_path_factory.mktemp("model")
    a = write_demo_csv(d / "a.csv", 200, 1.0, 0)
    from iakt_cli.cli import main

    with pytest.raises(SystemExit) as e:
        main(["learn", str(a), "--out", str(d / "m.json"), "--n-weights", "20"])
    assert e.value.code in (0, None)
    return a, d / "m.json", json.loads((d / "m.json").read_text())


@pytest.mark.parametrize(
    "extra,expect",
    [
        (["--alpha-z", "inf"], "--alpha-z must be in (0, 1e+06]"),  # wrote NaN/Infinity
        (["--alpha-z", "1e200"], "--alpha-z must be in (0, 1e+06]"),  # overflow warnings
        (["--alpha-x", "nan"], "--alpha-x must be in [0.001, 50]"),
        (["--alpha-x", "1e5"], "--alpha-x must be in [0.001, 50]"),  # divide-by-zero warnings
        (["--dims", ""], "no dimensions"),  # wrote an empty model
        (["--dims", "x,x,x"], "x given more than once"),  # reached 46.6 rad/s on replay
        (["--dims", " , "], "no dimensions"),
    ],
)
def test_learn_never_writes_a_broken_model(cli, tmp_path, extra, expect):
    a = write_demo_csv(tmp_path / "a.csv", 200, 1.0, 0)
    m = tmp_path / "m.json"
    one_line_error(*cli("learn", str(a), "--out", str(m), "--n-weights", "20", *extra)[::2], expect)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a.csv"]


MUTATIONS = [
    (lambda o: o["params"].update(scaling="bogus"), "unknown params.scaling 'bogus'"),
    (lambda o: o["widths"].__setitem__(3, 0.0), "widths must be > 0"),
    (lambda o: o["widths"].__setitem__(0, -1e-3), "widths must be > 0"),
    (lambda o: o["params"].update(alpha_z=-5.0), "params.alpha_z must be a finite number > 0"),
    (lambda o: o["params"].update(alpha_x=0.0), "params.alpha_x must be a finite number > 0"),
    (lambda o: o["params"].update(beta_z=0.0), "params.beta_z must be a finite number > 0"),
    (lambda o: o["params"].update(n_weights=2.5), "n_weights must be an integer"),
    (lambda o: o.update(dims=[]), "no dimensions"),
    (lambda o: o.update(dims=["x", "x"] + o["dims"][2:]), "x given more than once"),
    (lambda o: o.update(dims="xyz"), "dims must be a list"),
    (lambda o: o.update(tau=0.0), "tau must be a finite number > 0"),
    (lambda o: o.update(dt=-1.0), "dt must be a finite number > 0"),
    (lambda o: o["weights"][0].__setitem__(0, None), "weights has non-finite values"),
]


@pytest.mark.parametrize("mutate,expect", MUTATIONS)
def test_replay_refuses_broken_models(cli, tmp_path, good_model, mutate, expect):
    """Item 14 (replay accepted scaling 'bogus', widths <= 0, alpha_z < 0) and item 12
    (alpha_x = 0 exited 1): the one validation, on read, before any simulation."""
    _, _, obj = good_model
    o = json.loads(json.dumps(obj))
    mutate(o)
    bad = tmp_path / "bad.json"
    bad.write_text(json.dumps(o))
    for args in (["--out", str(tmp_path / "r.mcap")], ["--open-loop", "--out", str(tmp_path / "r.csv")]):
        one_line_error(*cli("replay", str(bad), *args)[::2], expect)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["bad.json"]


def test_nan_and_infinity_literals_are_refused(cli, tmp_path, good_model):
    _, m, _ = good_model
    text = m.read_text()
    bad = tmp_path / "bad.json"
    bad.write_text(text.replace('"alpha_z": 2000.0', '"alpha_z": Infinity', 1))
    assert "Infinity" in bad.read_text()
    one_line_error(*cli("replay", str(bad), "--open-loop", "--out", str(tmp_path / "r.csv"))[::2], "Infinity")
    one_line_error(
        *cli("replay", str(tmp_path), "--open-loop", "--out", str(tmp_path / "r.csv"))[::2], "directory"
    )


def test_the_same_validation_guards_the_writer(tmp_path):
    """A DMP whose fit produced NaN (alpha_z = inf) is refused by save_model: no file."""
    t = np.linspace(0, 1, 200)
    Y = np.column_stack([np.sin(t), np.cos(t)])
    with np.errstate(all="ignore"):  # a deliberately broken fit
        dmp = fit_dmp([Y], 0.005, DMPParams(n_weights=10, alpha_z=np.inf), ("x", "y"))
    with pytest.raises(ModelFileError, match="alpha_z"):
        save_model(tmp_path / "m.json", dmp, [], False)
    assert list(tmp_path.iterdir()) == []


def test_a_valid_model_round_trips(tmp_path, good_model):
    _, m, obj = good_model
    dmp, _ = load_model(m)
    save_model(tmp_path / "again.json", dmp, [], obj["aligned"])
    back, _ = load_model(tmp_path / "again.json")
    np.testing.assert_array_equal(back.weights, dmp.weights)
    assert back.dims == dmp.dims and back.params == dmp.params
