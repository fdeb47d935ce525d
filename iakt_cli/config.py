"""Configuration: one frozen dataclass per section, loaded from TOML, CLI overrides applied,
validated per field with the field's name in the error."""

from __future__ import annotations

import tomllib
from dataclasses import asdict, dataclass, field, fields, replace
from pathlib import Path
from typing import Any

from iakt_cli.errors import ConfigError, InvalidChoiceError
from iakt_cli.human.profiles import DEMONSTRATORS

MODES = ("gravity", "vtd", "iakt")
GRASPS = ("tool", "wrist")


@dataclass(frozen=True)
class SimConfig:
    """``control_rate`` [Hz]: 1000 (paper A's 1 ms cycle) by default; paper B used 500 Hz."""

    control_rate: float = 1000.0
    settle_time: float = 0.5  # [s] simulated after the plan ends (the hand holds still)
    tf_rate: float = 50.0  # [Hz] /tf decimation

    def __post_init__(self) -> None:
        if not (self.control_rate > 0 and self.control_rate <= 1000.0):
            raise ConfigError(f"sim.control_rate must be in (0, 1000] Hz, got {self.control_rate}")
        if self.settle_time < 0:
            raise ConfigError(f"sim.settle_time must be >= 0, got {self.settle_time}")


@dataclass(frozen=True)
class HumanConfig:
    demonstrator: str = "expert"
    participant: int | None = None
    grasp: str = "tool"

    def __post_init__(self) -> None:
        if self.demonstrator not in DEMONSTRATORS:
            raise InvalidChoiceError("demonstrator", self.demonstrator, DEMONSTRATORS)
        if self.grasp not in GRASPS:
            raise InvalidChoiceError("grasp", self.grasp, GRASPS)
        if self.participant is not None and self.participant < 1:
            raise ConfigError(f"human.participant must be >= 1, got {self.participant}")


@dataclass(frozen=True)
class TeachConfig:
    mode: str = "vtd"
    demos: int = 1
    seed: int = 0
    task: str = "square"  # a registered task (iakt_cli.tasks.registry)
    path: str | None = None
    schedule: tuple[float, ...] | None = None  # stiffness [N/m] of demonstrations 2..N (iakt)
    learn: bool = False  # gravity/vtd: batch-learn one DMP from all demos and replicate it
    assist_vtd: bool = True  # iakt: VTD on in the assisted demonstrations (paper A eq. 4)
    sim: SimConfig = field(default_factory=SimConfig)
    human: HumanConfig = field(default_factory=HumanConfig)

    def __post_init__(self) -> None:
        if self.mode not in MODES:
            raise InvalidChoiceError("mode", self.mode, MODES)
        if self.demos < 1:
            raise ConfigError(f"teach.demos must be >= 1, got {self.demos}")
        if self.seed < 0:
            raise ConfigError(f"teach.seed must be >= 0, got {self.seed}")
        if self.schedule is not None:
            if self.mode != "iakt":
                raise ConfigError("teach.schedule applies to mode 'iakt' only")
            if len(self.schedule) != self.demos - 1:
                raise ConfigError(
                    f"teach.schedule has {len(self.schedule)} value(s) but {self.demos} "
                    f"demonstrations need {self.demos - 1} (one per assisted demonstration)"
                )
            if any(not (0 < k <= 5000) for k in self.schedule):
                raise ConfigError(
                    f"teach.schedule values must be in (0, 5000] N/m, got {list(self.schedule)}"
                )
        if self.mode == "iakt" and self.schedule is None and 2.0 ** (self.demos - 1) * 100 > 5000:
            raise ConfigError(
                f"the default schedule 2^(i-1) 100 N/m reaches {2 ** (self.demos - 1) * 100:.0f} N/m "
                f"at demonstration {self.demos}, beyond the LWR4+'s 5000 N/m; use at most "
                "6 demonstrations or give --schedule"
            )
        if self.mode == "iakt" and self.demos < 2:
            raise ConfigError("mode 'iakt' needs --demos >= 2 (one free demonstration, then assisted ones)")
        if self.learn and self.mode == "iakt":
            raise ConfigError("--learn applies to gravity and vtd (mode iakt always learns)")
        if self.learn and self.path is not None:
            raise ConfigError("--learn teaches the square; it cannot be combined with --path")
        if self.mode == "iakt" and self.path is not None:
            raise ConfigError("mode 'iakt' teaches the square; --path applies to gravity and vtd")

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)


def parse_schedule(text: str) -> tuple[float, ...]:
    """``"200,400,800"`` -> ``(200.0, 400.0, 800.0)``; :class:`ConfigError` on anything else."""
    try:
        vals = tuple(float(v) for v in text.split(",") if v.strip())
    except ValueError:
        raise ConfigError(f"--schedule must be comma-separated numbers in N/m, got {text!r}") from None
    if not vals:
        raise ConfigError("--schedule is empty")
    return vals


def _section(cls: type, data: dict[str, Any], name: str) -> Any:
    known = {f.name for f in fields(cls)}
    unknown = sorted(set(data) - known)
    if unknown:
        raise ConfigError(
            f"unknown key(s) in [{name}]: {', '.join(unknown)}; valid: {', '.join(sorted(known))}"
        )
    try:
        return cls(**data)
    except TypeError as exc:
        raise ConfigError(f"[{name}]: {exc}") from None


def load_teach_config(path: Path | None, overrides: dict[str, Any]) -> TeachConfig:
    """TOML file (sections ``[teach]``, ``[sim]``, ``[human]``), then non-None overrides.

    Override keys: ``mode, demos, seed, path`` and ``sim.<field>``, ``human.<field>``.
    """
    raw: dict[str, Any] = {}
    if path is not None:
        try:
            raw = tomllib.loads(Path(path).read_text())
        except FileNotFoundError:
            raise ConfigError(f"{path}: no such config file") from None
        except tomllib.TOMLDecodeError as exc:
            raise ConfigError(f"{path}: invalid TOML ({exc})") from None
    teach = dict(raw.get("teach", {}))
    sim = dict(raw.get("sim", {}))
    human = dict(raw.get("human", {}))
    for k, v in overrides.items():
        if v is None:
            continue
        if k.startswith("sim."):
            sim[k[4:]] = v
        elif k.startswith("human."):
            human[k[6:]] = v
        else:
            teach[k] = v
    cfg = _section(
        TeachConfig,
        {
            **teach,
            "sim": _section(SimConfig, sim, "sim"),
            "human": _section(HumanConfig, human, "human"),
        },
        "teach",
    )
    return replace(cfg)
