"""The options of ``teach``, ``learn``, ``replay``, ``evaluate``, ``planing`` (and the ROS 2 bag
topics of ``align``, ``learn`` and ``evaluate``), each declared
once, as a field of the config's base class here: its default, help, CLI flag and what a
runner step may set. The CLI builds its typer options from these fields when it loads (so this
module imports nothing heavy: no MuJoCo, numba, NumPy); ``config`` adds the checks
(``__post_init__``) and the runner derives its step parameters from the same fields
(``config.step_params``). Adding an option is one field with :func:`opt`."""

from __future__ import annotations

from dataclasses import MISSING, dataclass, field
from pathlib import Path
from typing import Any

from iakt_cli.robot.lwr4 import RESIDUAL_FRACTION

MODES = ("gravity", "vtd", "iakt")
GRASPS = ("tool", "wrist")
ORIENTATIONS = ("components", "quaternion")
PLANING_CONDITIONS = ("compliant", "fixed", "both")
PLANK_LAYOUTS = ("radial", "tangential")  # iakt_cli.tasks.planing.LAYOUTS (tested equal)
ALPHA_VTD = 2.5  # VTD's force-feedforward gain, paper A IV-A (controller.ALPHA_VTD)


def opt(
    default: Any = MISSING, help: str = "", *, flag: str | None = None, step: str | None = None, **meta: Any
) -> Any:
    """A config field declared once. ``flag``: its CLI option (``""``: ``--the-field-name``;
    ``"--x/--no-x"``; ``"--no-x"``: a flag that sets the field False; None: no option);
    ``step``: the runner step parameter's name (``""``: the field's own; None: no step sets it);
    ``meta``: ``kind`` (the :class:`~iakt_cli.runner.params.Param` kind, default from the
    annotation), ``minimum``, ``choices``, ``required``."""
    md = {"flag": flag, "step": step, "help": help, **meta}
    if callable(default) and isinstance(default, type):
        return field(default_factory=default, metadata=md)
    return field(default=default, metadata=md)


@dataclass(frozen=True)
class SimFields:
    control_rate: float = opt(
        1000.0, "control rate [Hz], a divisor of 1000 in [10, 1000]", flag="--rate", step="rate"
    )
    settle_time: float = 0.5  # [s] simulated after the plan ends (the hand holds still)
    tf_rate: float = 50.0  # [Hz] /tf decimation (at most one /tf per control tick)


@dataclass(frozen=True)
class HumanFields:
    demonstrator: str = opt("expert", "expert | novice", flag="")
    participant: int | None = opt(None, "novice K of the population (>= 1)", flag="")
    # None: the task's (Task.grasp), which the teach config records
    grasp: str | None = opt(
        None,
        "tool (below the F/T sensor) | wrist (above it)  [default: the task's: square tool, planing wrist]",
        flag="",
        step="",
        choices=GRASPS,
    )
    internal_model_kg: float | None = None
    # the demonstrator's values instead of the profile's (a sensitivity study; HAND_OVERRIDES)
    stiffness: float | None = opt(None, "hand endpoint stiffness [N/m]", step="hand_stiffness")
    visual_delay: float | None = opt(None, "visual feedback delay [s]", step="")
    correction_gain: float | None = opt(None, "fraction of a seen deviation a correction removes", step="")
    press_force: float | None = opt(None, "pressing force [N]", step="")


@dataclass(frozen=True)
class TeachFields:
    mode: str = opt("vtd", "gravity | vtd | iakt", flag="", step="", choices=MODES)
    demos: int = opt(1, "number of demonstrations (>= 1)", flag="", step="", minimum=1)
    seed: int = opt(
        0, "random seed: the person, the noise, a task's workpiece (planing's plank) (>= 0)", flag=""
    )
    task: str = opt("square", "the task: square (paper A) | planing (paper B)", flag="", step="")
    path: str | None = opt(
        None, "recorded path CSV (t,x,y,z) instead of the square", flag="", step="", kind="input"
    )
    schedule: tuple[float, ...] | None = opt(
        None, "iakt: stiffness [N/m] of demos 2..N, e.g. 200,400,800", flag="", step=""
    )
    learn: bool = opt(
        False,
        "gravity/vtd: batch-learn one DMP from all demos and replicate it at 4000 N/m",
        flag="--learn/--no-learn",
        step="",
    )
    learn_force: bool = opt(
        False,
        "iakt, or --learn: the final model learns the contact force f_z too, replicated with "
        "paper B's hybrid z force control (needs --grasp wrist: the F/T sensor sees the contact alone)",
        flag="--learn-force/--no-learn-force",
        step="",
    )
    assist_vtd: bool = opt(
        True, "iakt: VTD in the assisted demos (default on)", flag="--assist-vtd/--no-assist-vtd", step=""
    )
    # 0: one session, random stream default_rng(seed); k >= 1: trial k of a series by the same
    # person (the person is still drawn from seed), stream default_rng([seed, k])
    trial: int = 0
    # the teaching robot's and its replication's (robot/lwr4.py)
    joint_friction_fraction: float = opt(
        RESIDUAL_FRACTION,
        "the joints' residual friction as a fraction of the identified values, in [0, 1] (0: frictionless)",
        flag="--joint-friction",
        step="",
    )
    alpha: float = opt(ALPHA_VTD, "VTD's force-feedforward gain (vtd, iakt)", flag="", step="")


@dataclass(frozen=True)
class LearnFields:
    demos: tuple[Path, ...] = opt(step="", help="demonstrations (.mcap/.csv or @STEP/FILE)")
    last: int | None = opt(
        3,
        "learn from the last K demonstrations (paper A: 3); 0 or 'all': every one",
        flag="",
        step="",
        minimum=0,
        choices=("all",),
    )
    aligned: bool = opt(True, "learn from unaligned trajectories", flag="--no-align", step="align")
    n_weights: int = opt(500, "basis functions per dimension", flag="", step="", minimum=2)
    alpha_z: float = opt(2000.0, "transformation gain alpha_z", flag="", step="")
    alpha_x: float = opt(1.1, "canonical system gain alpha_x", flag="", step="")
    scaling: str = opt(
        "amplitude", "amplitude (paper B) | goal (paper A)", flag="", step="", choices=("amplitude", "goal")
    )
    dims: str = opt(
        "auto",
        "comma list of dimensions among x,y,z,qw,qx,qy,qz,fz (x, y, z always); 'auto': what the "
        "demonstrations' task's method learns, as their logs record (square: x,y,z; planing: all 8), "
        "else every one they hold",
        flag="",
        step="",
    )
    orientation: str = opt(
        "components",
        "components (the papers: 4 independent dims) | quaternion (Ude et al. 2014)",
        flag="",
        step="",
        choices=ORIENTATIONS,
    )


@dataclass(frozen=True)
class ReplayFields:
    model: Path = opt(step="", kind="input", help="model file (@STEP of a learn step, or a file)")
    stiffness: float = opt(4000.0, "translational stiffness k_c [N/m]", flag="", step="")
    fixed_orientation: bool = opt(
        False, "hold the start orientation, maximally stiff", flag="--fixed-orientation", step=""
    )
    rate: float = opt(1000.0, "control rate [Hz], a divisor of 1000", flag="", step="")
    # None: the model's (its demonstrations' task), else square
    task: str | None = opt(
        None, "square | planing  [default: the task the model was taught on, else square]", flag="", step=""
    )
    seed: int = opt(0, "random seed: sensor noise, a task's workpiece (planing's plank) (>= 0)", flag="")
    settle: float = opt(0.5, "hold after the primitive ends [s]", step="", minimum=0)
    # a replication simulates the robot its demonstrations had: None takes the model's (``iakt
    # learn`` records it when its demonstrations agree), else RESIDUAL_FRACTION
    joint_friction_fraction: float | None = opt(
        None,
        "the joints' residual friction as a fraction of the identified values, in [0, 1]  "
        "[default: the robot the model's demonstrations were taught on, else 0.1]",
        flag="--joint-friction",
        step="",
    )
    other_task: bool = opt(
        False, "replay on --task although the model was taught on another task", flag="--other-task", step=""
    )


@dataclass(frozen=True)
class PlaningFields:
    condition: str = opt("both", "compliant | fixed | both", flag="", step="", choices=PLANING_CONDITIONS)
    strokes: int = opt(3, "strokes of the simulated demonstration (>= 1)", flag="", step="", minimum=1)
    demo: Path | None = opt(
        None,
        "recorded demonstration (CSV/MCAP or a ROS 2 bag's .mcap, with fx, fy, fz) instead of simulating one",
        flag="",
        step="",
    )
    seed: int = opt(0, "random seed: demonstrator noise and the plank (>= 0)", flag="")
    plank_distance: float | None = opt(
        None,
        "the plank's distance from the base axis [m] (paper B: 0.45): its nearest point (tangential) "
        "or its near end (radial)",
        flag="",
        step="",
        minimum=0,
    )
    n_weights: int = opt(500, "basis functions per DMP dimension (paper B: 500)", flag="", step="", minimum=2)
    orientation: str = opt(
        "components",
        "components (paper B: qw..qz as four DMP dimensions) | quaternion (Ude et al. 2014)",
        flag="",
        step="",
        choices=ORIENTATIONS,
    )
    plank_layout: str = opt(
        "radial",
        "radial (the plank along the arm's reach) | tangential (across it)",
        flag="",
        step="",
        choices=PLANK_LAYOUTS,
    )


@dataclass(frozen=True)
class EvaluateFields:
    logs: tuple[Path, ...] = opt((), "logs (.mcap/.csv or @STEP/FILE)", step="", required=True)
    template: str = opt(
        "square",
        "'square' (from the log's metadata), a file of x,y,z rows, or 'x,y,z;x,y,z;...'",
        flag="",
        step="",
    )
    reference: Path | None = opt(
        None, "demonstration to compare against (RMSE after DTW), any task", flag="", step=""
    )
    groups: tuple[str, ...] = opt((), "NAME=GLOB; give two to compare them", flag="--group")
    paired: bool | None = opt(
        None, "force the pairing (default: from the logs' seed/participant)", flag="--paired/--unpaired"
    )
    metric: str = opt(
        "template_distance_mm", "per-log value the group test compares, e.g. coverage, hausdorff_mm", flag=""
    )
    workers: int | None = opt(None, "processes evaluating logs in parallel (default: all cores)", flag="")
    radius_mm: float = opt(
        10.0, "coverage: a template point is drawn within this distance [mm]", flag="--radius"
    )
    strict: bool | None = None


@dataclass(frozen=True)
class BagFields:
    """What ``align``, ``learn`` and ``evaluate`` read of a ROS 2 bag (:mod:`iakt_cli.ros2`) or an
    MCAP recording (:func:`iakt_cli.mcap_read.renames`); a CSV recording refuses them."""

    pose_topic: str | None = opt(
        None,
        "the tool pose's topic: a ROS 2 bag's geometry_msgs/msg/PoseStamped topic, or an MCAP "
        "recording's (Foxglove PoseInFrame or Pose, JSON or protobuf)  [default: bags /tcp/pose, "
        "/tool_pose, /ee_pose or /tcp_pose, else the bag's only PoseStamped topic; MCAP /tcp/pose]",
        flag="",
    )
    wrench_topic: str | None = opt(
        None,
        "the F/T sensor's topic, or 'none': a ROS 2 bag's geometry_msgs/msg/WrenchStamped topic, or "
        "an MCAP recording's (force and torque)  [default: bags /ft/wrench, /wrench or "
        "/ft_sensor/wrench, else the bag's only WrenchStamped topic; MCAP /ft/wrench]",
        flag="",
    )
