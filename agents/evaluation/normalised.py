"""Normalised scores: a task's mean position error on a scale from its fixed schedule to its best
measured bound or planner (the D4RL convention: 0 for a reference, 100 for an expert).

Per task, an environment id on a scenario, ``configs/normalised_scores.yaml`` holds the reference
pair, each a measured row of the documentation's results pages:

    score = 100 * (fixed_m - mean_error_m) / (fixed_m - reference_m)

so the fixed schedule scores 0, the named reference 100, a policy better than the reference more
than 100 and one worse than the fixed schedule less than 0. A task without a pair has no score
(None), never a made-up one.

>>> round(normalised_score("hale_env/StarNav-v0", "day-cruise", 726.8), 1)  # greedy's row
81.9
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path

from pydantic import Field, model_validator

from hale_env.config import CONFIG_DIR, ConfigError, StrictModel, excerpt, read_yaml_mapping

NORMALISED_SCORES_PATH = CONFIG_DIR / "normalised_scores.yaml"
NAMESPACE = "hale_env/"


class TaskReference(StrictModel):
    """One task's reference pair, in metres of mean horizontal position error."""

    env_id: str = Field(min_length=1, description="a registered id, hale_env/NAME-vK")
    scenario: str = Field(min_length=1)
    fixed_m: float = Field(gt=0.0, description="the fixed schedule's mean error (score 0)")
    reference_policy: str = Field(min_length=1, description="the bound or planner that scores 100, as --policies names it")
    reference_m: float = Field(gt=0.0, description="its mean error (score 100)")
    source: str = Field(min_length=1, description="where the two rows were measured")

    @model_validator(mode="after")
    def _check(self):
        if not self.env_id.startswith(NAMESPACE):
            raise ValueError(f"env_id {self.env_id!r} must be a registered id, {NAMESPACE}NAME-vK")
        if not self.reference_m < self.fixed_m:
            raise ValueError(f"reference_m ({self.reference_m}) must be below fixed_m ({self.fixed_m}): the reference "
                             f"that scores 100 must fly less error than the fixed schedule")
        return self


class NormalisedScoresConfig(StrictModel):
    tasks: tuple[TaskReference, ...] = Field(min_length=1)


@dataclass(frozen=True)
class Reference:
    """A task's pair as the functions below use it."""

    zero_m: float
    zero_policy: str
    hundred_m: float
    hundred_policy: str
    source: str


def load_references(path: str | Path | None = None) -> dict[tuple[str, str], Reference]:
    """{(env_id, scenario): its Reference} from the config file (default
    ``configs/normalised_scores.yaml``); a ConfigError naming the file and the key when the file
    is malformed, names a task twice or gives a reference no better than the fixed schedule."""
    path = Path(path) if path is not None else NORMALISED_SCORES_PATH
    if path == NORMALISED_SCORES_PATH:
        return dict(_default_references())
    return _read(path)


@lru_cache(maxsize=1)
def _default_references() -> tuple[tuple[tuple[str, str], Reference], ...]:
    return tuple(_read(NORMALISED_SCORES_PATH).items())


def _read(path: Path) -> dict[tuple[str, str], Reference]:
    data = read_yaml_mapping(path, what="the normalised scores' reference pairs (a mapping with the key tasks)")
    cfg = NormalisedScoresConfig.from_dict(data, source=str(path))
    out: dict[tuple[str, str], Reference] = {}
    for k, task in enumerate(cfg.tasks):
        key = (task.env_id, task.scenario)
        if key in out:
            raise ConfigError(f"{path}: tasks[{k}]: {task.env_id} on {task.scenario} is given twice")
        out[key] = Reference(task.fixed_m, "fixed", task.reference_m, task.reference_policy, task.source)
    return out


def _full_id(env_id: str) -> str:
    if not isinstance(env_id, str) or not env_id.strip():
        raise ValueError(f"env_id must be an environment id such as hale_env/StarNav-v0, got {excerpt(env_id, 80)}")
    return env_id if "/" in env_id else NAMESPACE + env_id


def reference(env_id: str, scenario: str, path: str | Path | None = None) -> Reference | None:
    """The task's reference pair, or None when it has none. ``env_id`` is the registered id
    (``hale_env/StarNav-v0``) or its name alone (``StarNav-v0``, as ``hale-env aggregate``'s task
    names have it)."""
    if not isinstance(scenario, str) or not scenario.strip():
        raise ValueError(f"scenario must be a scenario name such as day-cruise, got {excerpt(scenario, 80)}")
    return load_references(path).get((_full_id(env_id), scenario))


def normalised_score(env_id: str, scenario: str, mean_error_m: float, path: str | Path | None = None) -> float | None:
    """``100 (fixed - error) / (fixed - reference)`` of the task's pair for a mean position error in
    metres, or None when the task has no pair. The error must be a finite number of metres, at
    least 0 (a boolean or a text is none): anything else is a ValueError that shows it."""
    if isinstance(mean_error_m, bool) or not isinstance(mean_error_m, (int, float)) or not math.isfinite(
            mean_error_m) or mean_error_m < 0.0:
        raise ValueError(f"mean_error_m must be a finite number of metres, at least 0, got {excerpt(mean_error_m, 80)}")
    ref = reference(env_id, scenario, path)
    if ref is None:
        return None
    return 100.0 * (ref.zero_m - float(mean_error_m)) / (ref.zero_m - ref.hundred_m)


__all__ = ["NORMALISED_SCORES_PATH", "NormalisedScoresConfig", "Reference", "TaskReference", "load_references",
           "normalised_score", "reference"]
