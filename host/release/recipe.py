"""A release recipe: the data file that says how a shipped model is made.

`models/recipes/shipped.json` is the one for models/lstm.onnx (`make model`). It holds
the simulated sessions the model trains on (layouts, sessions per layout, minutes,
seeds), the training configuration (host.learning.config.TrainConfig, the same keys
as a run's config.json) and the unseen layouts it is scored on afterwards. Unknown
keys and values of the wrong type are errors naming the file, so a typo cannot fall
back to a default.
"""

from __future__ import annotations

from dataclasses import dataclass, fields
from pathlib import Path
from typing import Any

from host.core.errors import InputError, read_json_file
from host.learning.config import TrainConfig

DEFAULT_RECIPE = Path("models/recipes/shipped.json")


@dataclass(frozen=True)
class SimSession:
    """One simulated session: directory name, furniture layout, length and seed."""

    name: str
    day: int
    minutes: float
    seed: int


@dataclass(frozen=True)
class TrainSessions:
    """Sessions per layout; session k of day D has seed seed_base + seed_per_day * D + k
    and lasts minutes_per_day / sessions_per_day."""

    days: tuple[int, ...]
    sessions_per_day: int
    minutes_per_day: float
    seed_base: int
    seed_per_day: int

    def sessions(self, minutes_per_day: float | None = None) -> list[SimSession]:
        minutes = (minutes_per_day or self.minutes_per_day) / self.sessions_per_day
        return [SimSession(f"day{day}_s{k}", day, minutes,
                           self.seed_base + self.seed_per_day * day + k)
                for day in self.days for k in range(self.sessions_per_day)]


@dataclass(frozen=True)
class HeldOut:
    """Layouts the model never sees, one session each (seed seed_base + seed_per_day * day),
    recorded through the firmware SIL and replayed."""

    days: tuple[int, ...]
    minutes: float
    seed_base: int
    seed_per_day: int

    def sessions(self, minutes: float | None = None) -> list[SimSession]:
        return [SimSession(f"heldout_day{day}", day, minutes or self.minutes,
                           self.seed_base + self.seed_per_day * day) for day in self.days]


@dataclass(frozen=True)
class Recipe:
    path: Path
    description: str
    train_sessions: TrainSessions
    train: TrainConfig
    held_out: HeldOut

    def as_dict(self) -> dict[str, Any]:
        """The recipe as loaded (defaults filled in), for the model card."""
        from dataclasses import asdict

        return {"path": str(self.path), "train_sessions": asdict(self.train_sessions),
                "train": asdict(self.train), "held_out": asdict(self.held_out)}


def _section(data: dict[str, Any], key: str, cls: type, path: Path) -> Any:
    """A JSON object into dataclass `cls`: every field required, nothing unknown."""
    value = data.get(key)
    if not isinstance(value, dict):
        raise InputError(f'"{key}" must be an object', path)
    names = [f.name for f in fields(cls)]
    unknown = sorted(set(value) - set(names))
    missing = [n for n in names if n not in value]
    if unknown or missing:
        raise InputError(f'"{key}": ' + "; ".join(
            part for part in (f"unknown {', '.join(unknown)}" if unknown else "",
                              f"missing {', '.join(missing)}" if missing else "") if part),
            path)
    out: dict[str, Any] = {}
    for f in fields(cls):
        v = value[f.name]
        if f.name == "days":
            if not (isinstance(v, list) and v and all(
                    isinstance(d, int) and not isinstance(d, bool) and d >= 0 for d in v)):
                raise InputError(f'"{key}.days" must be a non-empty list of day indices', path)
            out[f.name] = tuple(v)
        elif f.type == "float":
            if not (isinstance(v, (int, float)) and not isinstance(v, bool) and v > 0):
                raise InputError(f'"{key}.{f.name}" must be a positive number', path)
            out[f.name] = float(v)
        else:
            if not (isinstance(v, int) and not isinstance(v, bool) and v >= 0):
                raise InputError(f'"{key}.{f.name}" must be a whole number >= 0', path)
            out[f.name] = v
    return cls(**out)


def load_recipe(path: Path | str = DEFAULT_RECIPE) -> Recipe:
    path = Path(path)
    if not path.is_file():
        raise InputError("no such recipe file", path)
    data = read_json_file(path)
    if not isinstance(data, dict):
        raise InputError("a recipe must be a JSON object", path)
    unknown = sorted(set(data) - {"description", "train_sessions", "train", "held_out"})
    if unknown:
        raise InputError(f"unknown key(s) {', '.join(unknown)}", path)
    sessions = _section(data, "train_sessions", TrainSessions, path)
    if sessions.sessions_per_day < 1:
        raise InputError('"train_sessions.sessions_per_day" must be at least 1', path)
    return Recipe(path=path, description=str(data.get("description", "")),
                  train_sessions=sessions,
                  train=TrainConfig.from_dict(data.get("train"), path),
                  held_out=_section(data, "held_out", HeldOut, path))
