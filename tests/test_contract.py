"""The data contract: real messages written by McapLog validate against the schema table (the
contract's topics and the registered tasks'), and those of Foxglove's schemas against Foxglove's
own definitions (tests/foxglove_schemas.py)."""

from __future__ import annotations

import json

import jsonschema
import numpy as np
import pytest
from foxglove_schemas import official_schema
from mcap.reader import SeekingReader

from iakt_cli import foxglove_scene as fs
from iakt_cli.contract import DEFAULT_TOPICS, META_INTERVAL
from iakt_cli.logs import McapLog
from iakt_cli.tasks.base import log_task_state
from iakt_cli.tasks.registry import topics

TABLE = topics()
TOPICS = {t: name for t, (name, _schema) in TABLE.items()}
SCHEMAS = dict(TABLE.values())


def _write_every_topic(path, rng):
    """One log with every topic, the contract's and the tasks', values drawn at random (finite)."""
    extra = ("/task/state", "/plane/cut", "/dmp/state", "/task/scene", "/plank/surface")
    log = McapLog(path, {"seed": 7, "task": "square"}, extra_topics=extra)
    names = json.dumps([f"j{i}" for i in range(7)])
    for i in range(50):
        t = 1_000_000 * i + 17
        v = rng.normal(size=40)
        q = v[3:7] / np.linalg.norm(v[3:7])
        log.pose("/tcp/pose", t, v[:3], q)
        log.pose("/tcp/desired", t, v[7:10], q)
        log.wrench("/ft/wrench", t, v[10:16])
        log.wrench("/human/wrench", t, v[16:22])
        log.joints(t, names, v[:7], v[7:14], v[14:21], v[21:28])
        log.controller(t, "iakt", np.abs(v[:6]), np.abs(v[6:12]), v[12:18], bool(i % 2))
        log.dmp(t, float(abs(v[0])), v[1:4], '["x","y","z"]', float(v[5]))
        log.tf(t, [("world", "link1", v[:3], q), ("link1", "tool", v[3:6], q)])
        log_task_state(
            log, t, bool(i % 3), float(v[0]), float(v[1] * 1e-3), {"ink": float(v[2])} if i % 2 else None
        )
        log.message(  # /plane/cut
            ("plane_cut",),
            t,
            (
                float(v[0] * 1e-4),
                float(v[1]),
                float(v[2]),
                float(v[3] * 1e-9),
                float(v[4]),
                1.0 if i == 3 else 0.0,
            ),
        )
        # the scene topics, as iakt_cli.foxglove_scene builds them
        st = log.stamp(t)
        box = {
            "pose": fs.pose(v[:3], q),
            "size": fs.point(np.abs(v[3:6])),
            "color": fs.color(np.abs(v[6:10]) % 1),
        }
        ln = fs.line(v[:9].reshape(3, 3), (1, 0, 0, 1), 0.001, i % 2)
        log.json_message(
            "/scene", t, fs.scene_update([fs.entity(st, "world", f"e{i}", cubes=[box], spheres=[box])])
        )
        log.json_message("/task/scene", t, fs.scene_update([fs.entity(st, "link1", "l", lines=[ln])]))
        cells = {"height": v[:6].reshape(2, 3), "cut": v[6:12].reshape(2, 3)}
        log.json_message("/plank/surface", t, fs.grid(st, "world", v[:3], (1e-3, 5e-3), cells))
    log.interval(5_000_000, 40_000_000)
    return log.close(True)


def test_every_message_of_every_topic_validates_against_the_contract(tmp_path):
    path = _write_every_topic(tmp_path / "all.mcap", np.random.default_rng(3))
    r = SeekingReader(open(path, "rb"), validate_crcs=True)
    seen: dict[str, int] = {}
    validators = {name: jsonschema.Draft202012Validator(s) for name, s in SCHEMAS.items()}
    official = {
        name: jsonschema.Draft202012Validator(official_schema(name.removeprefix("foxglove.")))
        for name in SCHEMAS
        if name.startswith("foxglove.")
    }
    assert set(official) == {
        "foxglove.PoseInFrame", "foxglove.FrameTransforms", "foxglove.SceneUpdate", "foxglove.Grid",
        "foxglove.JointStates",
    }  # fmt: skip
    for schema, ch, msg in r.iter_messages():
        assert TOPICS[ch.topic] == schema.name and schema.encoding == "jsonschema"
        assert json.loads(schema.data) == SCHEMAS[schema.name]  # the file carries the table's schema
        validators[schema.name].validate(json.loads(msg.data))
        if schema.name.startswith("foxglove."):
            official[schema.name].validate(json.loads(msg.data))
        seen[ch.topic] = seen.get(ch.topic, 0) + 1
    assert seen == {t: 50 for t in TOPICS}
    meta = {m.name: m.metadata for m in r.iter_metadata()}
    y2000 = 946_684_800 * 10**9  # the log's start, 2000-01-01T00:00:00Z: the interval in log time
    assert meta[META_INTERVAL] == {"start_ns": str(y2000 + 5_000_000), "end_ns": str(y2000 + 40_000_000)}


def test_schemas_are_valid_json_schemas_and_have_teeth():
    for schema in SCHEMAS.values():
        jsonschema.Draft202012Validator.check_schema(schema)
    good = {
        "timestamp": {"sec": 1, "nsec": 5},
        "drawing": True,
        "nib_force": 1.5,
        "nib_compression": 2e-4,
        "extra": {"ink": 0.3},
    }
    jsonschema.validate(good, SCHEMAS["iakt.TaskState"])
    for broken in (
        {k: v for k, v in good.items() if k != "drawing"},  # a field missing
        {**good, "nib_force": "1.5"},  # a string where a number belongs
        {**good, "extra": {"ink": "wet"}},  # extra holds numbers only
        {**good, "unknown": 1},  # the schema is closed
    ):
        with pytest.raises(jsonschema.ValidationError):
            jsonschema.validate(broken, SCHEMAS["iakt.TaskState"])


def test_default_topics_are_a_subset_and_task_topics_are_opt_in(tmp_path):
    assert set(DEFAULT_TOPICS) < set(TOPICS)
    log = McapLog(tmp_path / "d.mcap", {})
    log.close(True)
    r = SeekingReader(open(tmp_path / "d.mcap", "rb"))
    assert {c.topic for c in r.get_summary().channels.values()} == set(DEFAULT_TOPICS)
    with pytest.raises(ValueError, match="/no/such"):
        McapLog(tmp_path / "e.mcap", {}, extra_topics=("/no/such",))
