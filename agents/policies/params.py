"""The tunable parameters of a hand-written policy: a small schema on the policy's class.

A policy declares the numbers a tuner may fit (:mod:`agents.tuning`) as a class attribute
``tunable``, a tuple of :class:`Param`; each is a keyword of the policy's constructor, with its
range (``low``, ``high``), its scale (``log``: searched in its logarithm) and its kind
(``integer``), and the attribute of a built policy that holds the value it runs with (``attr``,
default the name: how the tuner reads the untuned defaults off the incumbent). A class whose
parameters depend on the environment (those of the manoeuvres mean nothing where the
environment chooses no manoeuvre) says so in a classmethod ``tunable_for(env)``::

    class BrightestFirst(Policy):
        tunable = (Param("margin", 0.0, 1.0, doc="the fraction more stars a change must gain"),
                   Param("period", 1, 30, integer=True, doc="decisions between changes"))

        def __init__(self, env, margin=0.2, period=6): ...

:func:`tunable_parameters` gives a class's schema for an environment, :func:`check_params` checks
a set of values against it (a name it lacks, a value out of range or of the wrong kind, a number
that is not finite: a ValueError naming it).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np


@dataclass(frozen=True)
class Param:
    """One tunable number of a policy (module docstring)."""

    name: str
    low: float
    high: float
    log: bool = False
    integer: bool = False
    doc: str = ""
    attr: str | None = None

    def __post_init__(self):
        if not self.name.isidentifier():
            raise ValueError(f"a parameter's name must be a Python identifier, got {self.name!r}")
        for what, v in (("low", self.low), ("high", self.high)):
            if isinstance(v, bool) or not isinstance(v, (int, float, np.integer, np.floating)) or not math.isfinite(v):
                raise ValueError(f"parameter {self.name!r}: {what} must be a finite number, got {v!r}")
        if not self.low < self.high:
            raise ValueError(f"parameter {self.name!r}: low ({self.low}) must be below high ({self.high})")
        if self.log and self.low <= 0:
            raise ValueError(f"parameter {self.name!r}: a log-scaled range must be positive, got low {self.low}")
        if self.integer and (int(self.low) != self.low or int(self.high) != self.high):
            raise ValueError(f"parameter {self.name!r}: an integer's range must be whole numbers, got "
                             f"[{self.low}, {self.high}]")

    @property
    def attribute(self) -> str:
        return self.attr or self.name

    def check(self, value, where: str = "") -> Any:
        """``value`` as this parameter takes it (an int for an integer one, a float else), or a
        ValueError naming the parameter (and ``where``, a file say) when it is not a finite number
        of the right kind inside [low, high]."""
        at = f"{where}: " if where else ""
        if isinstance(value, bool) or not isinstance(value, (int, float, np.integer, np.floating)):
            raise ValueError(f"{at}{self.name} must be a number, got {value!r}")
        if not math.isfinite(float(value)):
            raise ValueError(f"{at}{self.name} must be a finite number, got {value!r}")
        if self.integer:
            if int(value) != value:
                raise ValueError(f"{at}{self.name} must be a whole number, got {value!r}")
            value = int(value)
        else:
            value = float(value)
        if not self.low <= value <= self.high:
            raise ValueError(f"{at}{self.name}={value!r} is outside its range [{self.low}, {self.high}]")
        return value

    def describe(self) -> dict:
        return {"name": self.name, "low": self.low, "high": self.high, "log": self.log, "integer": self.integer,
                "doc": self.doc}


def tunable_parameters(cls, env=None) -> tuple[Param, ...]:
    """The parameters of policy class ``cls`` a tuner may fit on ``env``: ``cls.tunable_for(env)``
    where the class has it, else ``cls.tunable``; a class with neither is a TypeError that says how
    to declare them."""
    if callable(getattr(cls, "tunable_for", None)) and env is not None:
        params = tuple(cls.tunable_for(env))
    else:
        params = tuple(getattr(cls, "tunable", ()) or ())
    if not params:
        raise TypeError(f"{getattr(cls, '__name__', cls)!r} declares no tunable parameters: give its class a "
                        f"'tunable' tuple of agents.policies.params.Param (see that module)")
    bad = [p for p in params if not isinstance(p, Param)]
    if bad:
        raise TypeError(f"{cls.__name__}.tunable must hold agents.policies.params.Param, got {bad[0]!r}")
    names = [p.name for p in params]
    if len(set(names)) != len(names):
        raise ValueError(f"{cls.__name__}: a tunable parameter is declared twice: {names}")
    return params


def check_params(params: tuple[Param, ...], values: dict, where: str = "") -> dict:
    """``values`` (name -> number) checked against ``params``; unknown names are a ValueError that
    lists the known ones."""
    by_name = {p.name: p for p in params}
    unknown = sorted(set(values) - set(by_name))
    if unknown:
        at = f"{where}: " if where else ""
        raise ValueError(f"{at}unknown parameter(s) {', '.join(unknown)}; the tunable ones: {', '.join(by_name)}")
    return {k: by_name[k].check(v, where) for k, v in values.items()}


__all__ = ["Param", "check_params", "tunable_parameters"]
