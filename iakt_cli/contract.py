"""The data contract of iakt's MCAP logs: topic -> schema name -> JSON schema, for the topics
of the robot and the loop (the tasks declare theirs).

:mod:`iakt_cli.logs` writes every channel with the schema named here (encoding ``jsonschema``,
messages ``json``); :mod:`iakt_cli.mcap_read` reads the same topics back; tests/test_contract.py
validates real messages written by :class:`iakt_cli.logs.McapLog` against the table (and the
Foxglove schemas against Foxglove's own definitions). Log time and every message timestamp =
the log's start time (UTC, the ``iakt`` record's ``start_time``; a fixed :data:`LOG_START` unless
a run gives its own, so that the same seed and config give the same bytes) + simulation time
[ns]. Units: SI (m, rad, N, Nm, kg, m^3) unless a field says otherwise.

==================== ========================= ===============================================
topic                schema                    content
==================== ========================= ===============================================
/tcp/pose            foxglove.PoseInFrame      measured tool-tip pose, frame ``world`` [m]
/tcp/desired         foxglove.PoseInFrame      the controller's x_des
/ft/wrench           iakt.Wrench               F_ext on the tool, world frame [N, Nm]
/human/wrench        iakt.Wrench               what the simulated hand applies, world frame
/joint_states        foxglove.JointStates      per joint: name, position [rad], velocity [rad/s],
                                               acceleration [rad/s^2] (of the tick's last physics
                                               step), effort [Nm] (the commanded torque)
/controller/state    iakt.ControllerState      mode, stiffness[6], damping[6], f_fwd[6], contact
/dmp/state           iakt.DMPState             phase, desired[], C_c (replay only, not a default)
/tf                  foxglove.FrameTransforms  the model's kinematic tree: every body relative to
                                               its parent body (decimated, 50 Hz)
/scene               foxglove.SceneUpdate      the workcell once at time 0: each body's geoms,
                                               frame-locked to its /tf frame; the task's own
==================== ========================= ===============================================

Attachment ``model.xml`` (``application/xml``): the MuJoCo model (MJCF) the run simulated.

A task adds its own topics (:class:`iakt_cli.tasks.base.TaskTopic`: topic, schema, message
template, the columns a reader takes), e.g. ``/task/state`` (every task), ``/plane/cut``
(planing) and its changing scene (``/task/scene``: the line drawn; ``/plank/surface``);
:func:`iakt_cli.tasks.registry.topics` is the whole table, this one and the registered tasks'.

Metadata records (name: keys, all values strings): ``iakt``: version, command line, mode, task,
the dimensions its method learns (``learned_dims``, JSON), seed, demo index, template (JSON),
demonstrator parameters and full config (JSON);
``iakt.status``: complete (``true``/``false``), reason, t [s]; ``iakt.interval``: start_ns,
end_ns, the demonstration's task interval in log time [ns].

Readers also accept ``/tcp/pose`` as Foxglove writes it: ``foxglove.PoseInFrame`` or
``foxglove.Pose`` in JSON or protobuf (the schema record carrying a FileDescriptorSet); and
``/joint_states`` as logs before foxglove.JointStates wrote it (:data:`OLD_JOINT_STATE`: arrays
``name``, ``position``, ``velocity``, ``effort``).
"""

from __future__ import annotations

import json
from datetime import UTC, datetime
from typing import Any

NUMBER = {"type": "number"}
# a vector and a quaternion: objects of required numbers x, y, z (and w)
_VEC3, _QUAT = (
    {"type": "object", "properties": dict.fromkeys(k, NUMBER), "required": list(k)} for k in ("xyz", "xyzw")
)
TIME = {
    "type": "object",
    "properties": {"sec": {"type": "integer", "minimum": 0}, "nsec": {"type": "integer", "minimum": 0}},
    "required": ["sec", "nsec"],
}
_ARR = {"type": "array", "items": NUMBER}
_STR = {"type": "string"}
BOOLEAN = {"type": "boolean"}


def object_schema(props: dict[str, Any], open_: bool = False) -> dict[str, Any]:
    """An object schema whose listed properties are all required; closed unless ``open_``."""
    return {"type": "object", "properties": props, "required": list(props), "additionalProperties": open_}


def message_schema(**props: Any) -> dict[str, Any]:
    """The (closed) schema of a message: its ``timestamp``, then ``props`` in order."""
    return object_schema({"timestamp": TIME, **props})


_NAMES = {"type": "array", "items": _STR}
_INT = {"type": "integer", "minimum": 0}
_VEC2 = object_schema(dict.fromkeys("xy", NUMBER))
_POINT = object_schema(dict.fromkeys("xyz", NUMBER))
_COLOR = object_schema(dict.fromkeys("rgba", NUMBER))
_POSE_C = object_schema({"position": _POINT, "orientation": object_schema(dict.fromkeys("xyzw", NUMBER))})
_NONE = {"type": "array", "maxItems": 0}  # a primitive list the scenes leave empty


def _items(schema: dict[str, Any]) -> dict[str, Any]:
    return {"type": "array", "items": schema}


# foxglove.SceneUpdate as iakt writes it (closed: the primitives used; Foxglove's own definition
# is the test's, tests/foxglove_schemas.py)
_SHAPE = object_schema({"pose": _POSE_C, "size": _POINT, "color": _COLOR})
_ENTITY = object_schema(
    {
        "timestamp": TIME,
        "frame_id": _STR,
        "id": _STR,
        "lifetime": TIME,
        "frame_locked": BOOLEAN,
        "metadata": _items(object_schema({"key": _STR, "value": _STR})),
        "arrows": _NONE,
        "cubes": _items(_SHAPE),
        "spheres": _items(_SHAPE),
        "cylinders": _items(
            object_schema(
                {
                    "pose": _POSE_C,
                    "size": _POINT,
                    "bottom_scale": NUMBER,
                    "top_scale": NUMBER,
                    "color": _COLOR,
                }
            )
        ),
        "lines": _items(
            object_schema(
                {
                    "type": {"enum": [0, 1, 2]},  # LINE_STRIP, LINE_LOOP, LINE_LIST
                    "pose": _POSE_C,
                    "thickness": NUMBER,
                    "scale_invariant": BOOLEAN,
                    "points": _items(_POINT),
                    "color": _COLOR,
                    "colors": _items(_COLOR),
                    "indices": _items(_INT),
                }
            )
        ),
        "triangles": _NONE,
        "texts": _NONE,
        "models": _NONE,
    }
)
SCENE_UPDATE = object_schema(
    {"deletions": _items(object_schema({"timestamp": TIME, "type": {"enum": [0, 1]}, "id": _STR})),
     "entities": _items(_ENTITY)}
)  # fmt: skip
# foxglove.Grid: ``data`` is bytes, base64 in JSON (Foxglove decodes it by contentEncoding)
GRID = message_schema(
    frame_id=_STR,
    pose=_POSE_C,
    column_count=_INT,
    cell_size=_VEC2,
    row_stride=_INT,
    cell_stride=_INT,
    fields=_items(object_schema({"name": _STR, "offset": _INT, "type": {"enum": list(range(9))}})),
    data={"type": "string", "contentEncoding": "base64"},
)
_POSE = object_schema({"position": _VEC3, "orientation": _QUAT})
_JOINT = ("position", "velocity", "acceleration", "effort")  # foxglove.JointState's numbers
_TRANSFORM = message_schema(parent_frame_id=_STR, child_frame_id=_STR, translation=_VEC3, rotation=_QUAT)
SCHEMAS: dict[str, dict[str, Any]] = {
    "foxglove.PoseInFrame": message_schema(frame_id=_STR, pose=_POSE),
    "iakt.Wrench": message_schema(frame_id=_STR, force=_VEC3, torque=_VEC3),
    "foxglove.JointStates": message_schema(
        joints=_items(object_schema({"name": _STR, **dict.fromkeys(_JOINT, NUMBER)}))
    ),
    "iakt.ControllerState": message_schema(
        mode=_STR, stiffness=_ARR, damping=_ARR, f_fwd=_ARR, contact=BOOLEAN
    ),
    "iakt.DMPState": message_schema(phase=NUMBER, desired=_ARR, dims=_NAMES, C_c=NUMBER),
    "foxglove.FrameTransforms": object_schema({"transforms": {"type": "array", "items": _TRANSFORM}}),
    "foxglove.SceneUpdate": SCENE_UPDATE,
}

TOPICS: dict[str, str] = {
    "/tcp/pose": "foxglove.PoseInFrame",
    "/tcp/desired": "foxglove.PoseInFrame",
    "/ft/wrench": "iakt.Wrench",
    "/human/wrench": "iakt.Wrench",
    "/joint_states": "foxglove.JointStates",
    "/controller/state": "iakt.ControllerState",
    "/dmp/state": "iakt.DMPState",
    "/tf": "foxglove.FrameTransforms",
    "/scene": "foxglove.SceneUpdate",
}

# what a log writes unless told otherwise (all of the above but /dmp/state, which a replay adds);
# a task's topics are added with ``extra_topics``
DEFAULT_TOPICS: tuple[str, ...] = tuple(t for t in TOPICS if t != "/dmp/state")

# the UTC time of simulation time 0 unless a run gives its own (McapLog's start_time): fixed, so
# that a run's bytes depend on its seed and config alone (not when it ran)
LOG_START = "2000-01-01T00:00:00Z"


def utc_ns(text: str) -> int:
    """An ISO 8601 time with its UTC offset (``Z`` or ``+hh:mm``), at or after 1970, as
    nanoseconds since the Unix epoch (whole microseconds, as :mod:`datetime` holds it)."""
    t = datetime.fromisoformat(text)
    if t.tzinfo is None:
        raise ValueError(f"start time {text!r} has no UTC offset (e.g. 2000-01-01T00:00:00Z)")
    d = t - datetime(1970, 1, 1, tzinfo=UTC)
    ns = (d.days * 86_400 + d.seconds) * 1_000_000_000 + d.microseconds * 1_000
    if ns < 0:
        raise ValueError(f"start time {text!r} is before 1970 (MCAP log times are unsigned)")
    return ns


META_RUN = "iakt"
META_STATUS = "iakt.status"
META_INTERVAL = "iakt.interval"

# the columns of a recording (iakt_cli.recordings.Demo) /tcp/pose and /ft/wrench give
POSE_COLS = ("x", "y", "z")
QUAT_COLS = ("qw", "qx", "qy", "qz")
FORCE_COLS = ("fx", "fy", "fz")
TORQUE_COLS = ("tx", "ty", "tz")

# schema names a reader accepts on /tcp/pose (Foxglove's own, JSON or protobuf)
POSE_SCHEMAS = ("foxglove.PoseInFrame", "foxglove.Pose")
# /joint_states as earlier logs wrote it: arrays name[], position[], velocity[], effort[]
OLD_JOINT_STATE = "iakt.JointState"


def schema_bytes(schema: dict[str, Any]) -> bytes:
    """A JSON schema as stored in the MCAP schema record (compact, key order kept)."""
    return json.dumps(schema, separators=(",", ":")).encode()
