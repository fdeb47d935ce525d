"""Property-based fuzzing (issue 12, "must show"): CSV recordings, model files and TOML configs.

Any input either works (exit 0, its output there) or fails with one line on stderr and exit 2,
and leaves nothing behind: no output, no ``.part`` file. No simulation runs here: recordings go
through learn, align and evaluate, models through the open-loop rollout, configs through teach
up to the simulation (which is replaced by a stub)."""

from __future__ import annotations

import contextlib
import io
import json
import math
import sys
import tempfile
from functools import lru_cache
from pathlib import Path
from unittest import mock

from hypothesis import HealthCheck, event, given, settings
from hypothesis import strategies as st
from test_cli import teach_result, write_demo_csv

from iakt_cli.cli import main

FUZZ = settings(
    max_examples=40, deadline=None, derandomize=True, suppress_health_check=[HealthCheck.too_slow]
)
TRI = "0.5,0,0;0.6,0,0;0.6,0.1,0"


def run(args: list[str]) -> tuple[int, str]:
    """The ``iakt`` entry point in-process: (exit code, stderr)."""
    err = io.StringIO()
    old = sys.argv
    sys.argv = ["iakt", *args]
    try:
        with contextlib.redirect_stderr(err), contextlib.redirect_stdout(io.StringIO()):
            main(args)
        code = 0
    except SystemExit as exc:
        code = int(exc.code or 0)
    finally:
        sys.argv = old
    return code, err.getvalue()


def files_under(d: Path) -> set[str]:
    return {str(p.relative_to(d)) for p in d.rglob("*")}


def check_contract(
    code: int, err: str, d: Path, inputs: set[str], outputs: set[str], args: list[str]
) -> None:
    event(f"exit {code}")  # --hypothesis-show-statistics: how many inputs were accepted
    assert "Traceback" not in err, (args, err)
    assert not [f for f in files_under(d) if f.endswith(".part")], (args, files_under(d))
    if code == 0:
        assert outputs <= files_under(d), (args, err)
        return
    lines = [ln for ln in err.strip().splitlines() if ln]
    assert code == 2 and len(lines) == 1 and lines[0].startswith("error: "), (args, code, err)
    assert files_under(d) == inputs, (args, err, files_under(d) - inputs)


# --- CSV recordings ---------------------------------------------------------------------------
COLS = ["t", "x", "y", "z", "qw", "qx", "qy", "qz", "fx", "fy", "fz", "contact", "note"]
cell = st.one_of(
    st.floats(allow_nan=True, allow_infinity=True).map(repr),
    st.floats(-1.0, 1.0).map(lambda v: f"{v:.6g}"),
    st.integers(-3, 3).map(str),
    st.sampled_from(["", "nan", "inf", "a", '"', "1e400", "0x10", " "]),
)


@st.composite
def csv_text(draw: st.DrawFn) -> bytes:
    if draw(st.integers(0, 9)) == 0:
        return draw(st.binary(max_size=200))
    cols = draw(st.lists(st.sampled_from(COLS), min_size=0, max_size=9, unique=True))
    if draw(st.booleans()):  # a plausible recording, perturbed
        cols = ["t", "x", "y", "z", *[c for c in cols if c not in "txyz"]]
        n = draw(st.integers(0, 30))
        clean = draw(st.integers(0, 2)) > 0  # mostly well-formed: reach the accepting paths
        bad_steps = st.sampled_from([0.002] * 12 + [0.0, -0.001, 0.003])
        steps = [0.002] * n if clean else draw(st.lists(bad_steps, min_size=n, max_size=n))
        value = st.floats(0.0, 0.1).map(lambda v: f"{0.5 + v:.6g}")
        t, rows = 0.0, []
        for k in range(n):
            t += steps[k] if k else 0.0
            vals = [f"{t:.6f}"] + [draw(value if clean else st.one_of(value, cell)) for _ in cols[1:]]
            rows.append(",".join(vals))
    else:
        n = draw(st.integers(0, 8))
        rows = [",".join(draw(cell) for _ in cols) for _ in range(n)]
    sep = draw(st.sampled_from(["\n", "\r\n"]))
    return (",".join(cols) + sep + sep.join(rows) + sep).encode()


@FUZZ
@given(data=csv_text(), command=st.sampled_from(["learn", "align", "evaluate"]))
def test_fuzz_csv_recordings(data: bytes, command: str) -> None:
    with tempfile.TemporaryDirectory() as tmp:
        d = Path(tmp)
        f = d / "rec.csv"
        f.write_bytes(data)
        if command == "learn":
            args, outs = ["learn", str(f), "--out", str(d / "m.json"), "--n-weights", "2"], {"m.json"}
        elif command == "align":
            args, outs = ["align", str(f), str(f), "--out", str(d / "al")], {"al/align_report.json"}
        else:
            args, outs = ["evaluate", str(f), "--template", TRI, "--csv", str(d / "e.csv")], {"e.csv"}
        code, err = run(args)
        check_contract(code, err, d, {"rec.csv"}, outs, args)


# --- model files ------------------------------------------------------------------------------
@lru_cache(maxsize=1)
def valid_model() -> str:
    d = Path(tempfile.mkdtemp(prefix="iakt-fuzz-"))
    a = write_demo_csv(d / "a.csv", 60, 1.0, 0)
    code, err = run(["learn", str(a), "--out", str(d / "m.json"), "--n-weights", "5", "--dims", "x,y,z,fz"])
    assert code == 0, err
    return (d / "m.json").read_text()


json_value = st.recursive(
    st.none() | st.booleans() | st.integers(-10, 10**6) | st.floats() | st.text(max_size=5),
    lambda inner: st.lists(inner, max_size=6) | st.dictionaries(st.text(max_size=4), inner, max_size=3),
    max_leaves=12,
)
MODEL_KEYS = ["format", "version", "dims", "params", "tau", "dt", "y0", "goal", "amplitude", "yd0",
              "centres", "widths", "weights", "quaternion_dmp"]  # fmt: skip
PARAM_KEYS = ["n_weights", "alpha_z", "beta_z", "alpha_x", "x0", "scaling", "width_factor"]


@st.composite
def model_text(draw: st.DrawFn) -> str:
    obj = json.loads(valid_model())
    for _ in range(draw(st.integers(1, 3))):
        where = draw(st.sampled_from(["top", "params", "element", "benign"]))
        if where == "benign":  # a plausible value where one belongs: reach the accepting path
            k = draw(st.sampled_from(["tau", "dt", "weights", "y0"]))
            f = draw(st.floats(0.5, 2.0))
            obj[k] = (
                [[w * f for w in row] for row in obj[k]] if k == "weights"
                else [v * f for v in obj[k]] if k == "y0" else obj[k] * f
            )  # fmt: skip
            continue
        if where == "top":
            k = draw(st.sampled_from(MODEL_KEYS))
            if draw(st.booleans()):
                obj.pop(k, None)
            else:
                obj[k] = draw(json_value)
        elif where == "params" and isinstance(obj.get("params"), dict):
            obj["params"][draw(st.sampled_from(PARAM_KEYS))] = draw(
                st.one_of(json_value, st.floats(-1e3, 1e7), st.sampled_from(["goal", "amplitude"]))
            )
        else:
            k = draw(st.sampled_from(["y0", "goal", "widths", "centres", "weights", "dims"]))
            v = obj.get(k)
            if isinstance(v, list) and v:
                v[draw(st.integers(0, len(v) - 1))] = draw(json_value)
    if draw(st.integers(0, 9)) == 0:  # truncated
        text = json.dumps(obj)
        return text[: draw(st.integers(0, len(text)))]
    return json.dumps(obj)  # NaN and Infinity literals included, as a careless writer would


@FUZZ
@given(text=model_text(), suffix=st.sampled_from([".csv", ".mcap"]))
def test_fuzz_model_files(text: str, suffix: str) -> None:
    with tempfile.TemporaryDirectory() as tmp:
        d = Path(tmp)
        (d / "m.json").write_text(text)
        args = ["replay", str(d / "m.json"), "--open-loop", "--out", str(d / f"r{suffix}")]
        code, err = run(args)
        check_contract(code, err, d, {"m.json"}, {f"r{suffix}"}, args)


# --- TOML configs -----------------------------------------------------------------------------
KEYS = {
    "teach": ["mode", "demos", "seed", "path", "schedule", "learn", "bogus"],
    "sim": ["control_rate", "settle_time", "tf_rate", "rate"],
    "human": ["demonstrator", "participant", "grasp", "hand"],
}
toml_scalar = st.one_of(
    st.integers(-3, 2000).map(str),
    st.floats(allow_nan=True, allow_infinity=True).map(
        lambda v: (
            "nan" if math.isnan(v) else ("inf" if v == math.inf else "-inf" if v == -math.inf else repr(v))
        )
    ),
    st.sampled_from(['"vtd"', '"gravity"', '"iakt"', '"novice"', '"expert"', '"wrist"', '"tool"', '"x"']),
    st.sampled_from(["true", "false", '"three"', "[200, 400]", "[]", '["a"]', "1979-05-27"]),
)


@st.composite
def toml_text(draw: st.DrawFn) -> str:
    if draw(st.integers(0, 14)) == 0:
        return draw(st.text(max_size=40))
    parts = []
    for sec in draw(st.lists(st.sampled_from([*KEYS, "extra"]), max_size=3, unique=True)):
        keys = KEYS.get(sec, ["a"])
        body = "\n".join(
            f"{k} = {draw(toml_scalar)}"
            for k in draw(st.lists(st.sampled_from(keys), max_size=3, unique=True))
        )
        parts.append(f"[{sec}]\n{body}\n")
    if draw(st.integers(0, 9)) == 0:
        parts.append(f"teach = {draw(toml_scalar)}\n")
    return "\n".join(parts)


@FUZZ
@given(text=toml_text())
def test_fuzz_toml_configs(text: str) -> None:
    import iakt_cli.procedures.iakt as iakt_mod
    import iakt_cli.procedures.teach as teach_mod

    def fake_run(cfg, out, *a, **k):  # the simulation is not what is fuzzed here
        return teach_result(cfg)

    with tempfile.TemporaryDirectory() as tmp:
        d = Path(tmp)
        (d / "c.toml").write_text(text)
        args = ["teach", "--config", str(d / "c.toml"), "--out", str(d / "o")]
        with (
            mock.patch.object(teach_mod, "prepare_teach", lambda cfg: None),
            mock.patch.object(teach_mod, "run_teach", fake_run),
            mock.patch.object(iakt_mod, "run_iakt", fake_run),
        ):
            code, err = run(args)
        check_contract(code, err, d, {"c.toml"}, {"o"}, args)
