"""The system's limits (a file-size limit, no space) and failed runs asked for ``--json``: one
line on stderr naming the cause, exit 2 for a resource fault, the log written so far kept as
``.incomplete.mcap``; with ``--json`` the failure as a JSON object on stdout too."""

from __future__ import annotations

import errno
import json
import os
import resource
import signal
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from conftest import HANG_S
from test_cli import one_line_error, write_demo_csv
from test_teach import short_path

from iakt_cli.errors import ResourceError, RunFailed, resource_error
from iakt_cli.recordings import read_demo

ROOT = Path(__file__).resolve().parents[1]


def _limited(limit: int, args: list[str]) -> subprocess.CompletedProcess[str]:
    """``iakt ARGS`` in a subprocess whose files may not grow past ``limit`` bytes (RLIMIT_FSIZE,
    SIGXFSZ ignored: a write past it fails with EFBIG)."""

    def limit_files() -> None:
        signal.signal(signal.SIGXFSZ, signal.SIG_IGN)
        resource.setrlimit(resource.RLIMIT_FSIZE, (limit, limit))

    return subprocess.run(
        [sys.executable, "-m", "iakt_cli", *args], preexec_fn=limit_files, capture_output=True, text=True,
        env=dict(os.environ, PYTHONPATH=str(ROOT)), timeout=HANG_S,
    )  # fmt: skip


def test_a_file_size_limit_in_teach_keeps_the_log_incomplete_and_exits_2(cli, tmp_path):
    p = short_path(tmp_path)
    # the same run without the limit first: the reference, and the compiled kernels cached (a
    # compilation under the limit could not save its cache)
    code, _o, err = cli("teach", "--path", str(p), "--out", str(tmp_path / "full"))
    assert code == 0, err
    whole = read_demo(tmp_path / "full" / "demo_01.mcap")
    r = _limited(150_000, ["teach", "--path", str(p), "--out", str(tmp_path / "cut")])
    kept = tmp_path / "cut" / "demo_01.incomplete.mcap"
    said = f"file too large for the file-size limit (EFBIG); the log written so far is kept as {kept}"
    one_line_error(r.returncode, r.stderr, said)
    assert sorted(os.listdir(tmp_path / "cut")) == ["demo_01.incomplete.mcap", "summary.json"]
    status = json.loads((tmp_path / "cut" / "summary.json").read_text())["status"]
    assert status.startswith("stopped: OSError"), status
    notes: list[str] = []
    cut = read_demo(kept, on_note=notes.append)  # truncated: read up to its last complete chunk
    assert "truncated MCAP" in notes[0] and 10 < len(cut.t) < len(whole.t)
    np.testing.assert_allclose(cut.positions, whole.positions[: len(cut.t)], rtol=0, atol=1e-12)


def test_a_file_size_limit_in_learn_names_the_model_and_leaves_nothing(cli, tmp_path):
    a = write_demo_csv(tmp_path / "a.csv", 1000, 1.0, 0)
    code, _o, err = cli("learn", str(a), "--out", str(tmp_path / "full.json"))  # any kernel cached
    assert code == 0 and (tmp_path / "full.json").stat().st_size > 20_000, err
    out = tmp_path / "m.json"
    r = _limited(20_000, ["learn", str(a), "--out", str(out)])
    one_line_error(r.returncode, r.stderr, f"(EFBIG); while writing {out}")
    assert sorted(os.listdir(tmp_path)) == ["a.csv", "full.json"]


@pytest.mark.parametrize(
    "exc, expect",
    [
        (OSError(errno.ENOSPC, "No space left on device"), "no space left on the device (ENOSPC)"),
        (OSError(errno.ENAMETOOLONG, "Name too long", "x" * 9), "file name too long (ENAMETOOLONG): xxx"),
        (MemoryError(), "out of memory (MemoryError)"),
        (OSError(errno.EACCES, "Permission denied"), None),  # not a resource: stays an internal error
    ],
)
def test_resource_faults_are_usage_errors_naming_the_limit(exc, expect):
    res = resource_error(exc)
    if expect is None:
        assert res is None
    else:
        assert isinstance(res, ResourceError) and res.exit_code == 2 and str(res).startswith(expect)


def test_no_space_in_a_command_is_one_line_and_exit_2(cli, tmp_path, monkeypatch):
    from iakt_cli.procedures import learn as lm

    def full(cfg, out):
        raise OSError(errno.ENOSPC, "No space left on device")

    monkeypatch.setattr(lm, "learn_files", full)
    a = write_demo_csv(tmp_path / "a.csv", 300, 1.0, 0)
    code, _o, err = cli("learn", str(a), "--out", str(tmp_path / "m.json"))
    one_line_error(code, err, "no space left on the device (ENOSPC)")


def _failure(stdout: str) -> dict[str, object]:
    (obj,) = [json.loads(stdout)]  # one JSON object, nothing else on stdout
    return obj


def test_json_of_a_refused_run_is_a_json_failure_with_the_exit_code(cli, tmp_path):
    code, out, err = cli("teach", "--demos", "0", "--json", "--out", str(tmp_path / "o"))
    one_line_error(code, err, "teach.demos must be in [1, 1000], got 0")
    assert _failure(out) == {
        "status": "failed", "error": "ConfigError", "message": "teach.demos must be in [1, 1000], got 0",
        "exit_code": 2,
    }  # fmt: skip
    code, out, err = cli("evaluate", str(tmp_path / "none.mcap"), "--json")
    assert code == 2 and _failure(out)["error"] == "InputFileError" and "no such file" in err
    code, out, _err = cli("learn", str(tmp_path / "none.mcap"), "--out", str(tmp_path / "m.json"))
    assert code == 2 and out == ""  # no --json asked: stdout stays empty


def test_json_of_a_run_that_fails_or_is_interrupted_says_so(cli, tmp_path, monkeypatch):
    from iakt_cli.procedures import planing as pm

    def fails(cfg, out, command, progress, setup):
        raise RunFailed("demonstration: contact lost at t = 3.2 s")

    monkeypatch.setattr(pm, "prepare_planing", lambda cfg, out: None)
    monkeypatch.setattr(pm, "run_planing", fails)
    code, out, err = cli("planing", "--out", str(tmp_path / "p"), "--json")
    assert code == 1 and "contact lost at t = 3.2 s" in err
    assert _failure(out)["status"] == "failed" and _failure(out)["error"] == "RunFailed"

    def interrupted(cfg, out, command, progress, setup):
        raise KeyboardInterrupt

    monkeypatch.setattr(pm, "run_planing", interrupted)
    code, out, err = cli("planing", "--out", str(tmp_path / "q"), "--json")
    assert code == 130 and _failure(out) == {
        "status": "interrupted", "error": "Interrupted",
        "message": "interrupted; the logs written so far are kept", "exit_code": 130,
    }  # fmt: skip


def test_a_file_size_limit_in_the_runs_of_an_experiment_is_exit_2_naming_it(cli, tmp_path):
    p = short_path(tmp_path)
    code, _o, err = cli("teach", "--path", str(p), "--out", str(tmp_path / "warm"))  # kernels cached
    assert code == 0, err
    exp = tmp_path / "one.toml"
    exp.write_text(
        'name = "one"\nanalysis = "summary"\nseeds = [1]\nparticipants = { demonstrator = "expert" }\n'
        f'[[conditions.vtd]]\nname = "teach"\nkind = "teach"\nmode = "vtd"\ndemos = 1\npath = "{p}"\n'
    )
    r = _limited(150_000, ["run", str(exp), "--workers", "1", "--out", str(tmp_path / "x")])
    kept = tmp_path / "x" / "runs" / "vtd-s1-expert" / "vtd" / "teach" / "demo_01.incomplete.mcap"
    lines = [ln for ln in r.stderr.splitlines() if ln.startswith("error:")]
    assert r.returncode == 2 and len(lines) == 1 and "Traceback" not in r.stderr, r.stderr
    assert lines[0].startswith("error: 1 of 1 run(s) failed; run vtd-s1-expert: step vtd/teach (teach): ")
    assert (
        f"file too large for the file-size limit (EFBIG); the log written so far is kept as {kept}"
        in lines[0]
    )
    assert kept.exists() and not (tmp_path / "x" / "results.md").exists()
