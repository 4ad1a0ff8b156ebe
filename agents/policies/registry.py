"""Policies built from spec strings, as the CLI's ``--policies`` gives them.

:func:`make_policy` builds one from a spec: ``NAME`` or ``NAME:key=value[,key=value...]`` for a
hand-written policy ("fixed", "fixed:period=20", "random:seed=3", "greedy", "greedy:margin=0.3",
"info-greedy:horizon=5", "lookahead:horizon=5,corridor=1"), the same under a label of its own
(``LABEL=NAME:options``, :func:`unlabelled`), or ``NAME=ARG`` for a loader registered with
:func:`register_loader`; :func:`split_policy_list` cuts a comma-separated list into specs.

The registry names each policy by its entry point, ``"module:Class"`` (a loader may be one too,
``"module:function"``), resolved with :mod:`importlib` when a policy is made, as Gymnasium's
``register(id, entry_point="module:Class")`` does: this module imports no policy, so the
registry sits beside the policies it names without an import circle, and a policy's module is
loaded only when it is used.
"""

from __future__ import annotations

import importlib
from typing import Any, Callable


def flag(text: str) -> bool:
    """A policy option's boolean: 1 / true / yes or 0 / false / no (any case)."""
    t = text.strip().lower()
    if t in ("1", "true", "yes"):
        return True
    if t in ("0", "false", "no"):
        return False
    raise ValueError(f"{text!r} is not 0/1, true/false or yes/no")


# name -> (entry point "module:Class", {spec key: (keyword argument, type)})
_CORRIDOR = {"corridor_sigmas": ("corridor_sigmas", float)}
HAND_WRITTEN: dict[str, tuple[str, dict[str, tuple[str, Callable[[str], Any]]]]] = {
    "fixed": ("agents.policies.heuristic:FixedSchedulePolicy", {"period": ("period_steps", int),
                                                                "rotation": ("rotation", int)}),
    "random": ("agents.policies.heuristic:RandomPolicy", {"seed": ("seed", int)}),
    "greedy": ("agents.policies.heuristic:GreedySkyPolicy",
               {"margin": ("margin", float), **{w: (w, float) for w in ("sun_weight", "moon_weight",
                                                                         "elevation_weight", "magnitude_weight")},
                **_CORRIDOR}),
    # a bound, not a policy: see agents/policies/lookahead.py
    "lookahead": ("agents.policies.lookahead:LookaheadPolicy",
                  {"horizon": ("horizon", int), "corridor": ("corridor", flag), "futures": ("futures", int)}),
    # the information-driven manager (one step, or K)
    "info-greedy": ("agents.policies.info_greedy:InfoGreedyPolicy",
                    {"horizon": ("horizon", int), "continuation": ("continuation", str),
                     "attitude_weight": ("attitude_weight", float), **_CORRIDOR}),
}

# the pointing task's (hale_env/StarTrack-v0) policies under the same names: make_policy takes
# this table for an environment of that id (agents/policies/pointing.py)
TRACK_POLICIES: dict[str, tuple[str, dict[str, tuple[str, Callable[[str], Any]]]]] = {
    "fixed": ("agents.policies.pointing:TrackFixedPolicy", {"dwell": ("dwell", int)}),
    "greedy": ("agents.policies.pointing:TrackGreedyPolicy",
               {"attitude_weight": ("attitude_weight", float), "dwell": ("dwell", int),
                "keep_margin": ("keep_margin", float)}),
    "planner": ("agents.policies.pointing:TrackPlannerPolicy", {"depth": ("depth", int), "beam": ("beam", int),
                                                                "attitude_weight": ("attitude_weight", float)}),
    "lookahead": ("agents.policies.lookahead:LookaheadPolicy",
                  {"horizon": ("horizon", int), "futures": ("futures", int)}),
}

# name -> loader(env, arg), or its entry point "module:function", for specs "NAME=ARG" (e.g. a
# learned model "ppo=PATH"), see register_loader
LOADERS: dict[str, Callable[[Any, str], Any] | str] = {}


def _check_entry_point(target: str) -> tuple[str, str]:
    module, sep, attr = target.partition(":")
    if not (sep and module.strip() and attr.strip()):
        raise ValueError(f"an entry point is 'module:attribute', got {target!r}")
    return module.strip(), attr.strip()


def load_entry_point(target: str | Callable) -> Callable:
    """The object an entry point ``"module:attribute"`` names (imported now); a callable as it is."""
    if callable(target):
        return target
    module, attr = _check_entry_point(target)
    obj: Any = importlib.import_module(module)
    for part in attr.split("."):
        obj = getattr(obj, part)
    return obj


def register_loader(name: str, loader: Callable[[Any, str], Any] | str) -> None:
    """Let :func:`make_policy` build ``NAME=ARG`` specs: ``loader(env, ARG)`` (a callable, or its
    entry point ``"module:function"``) must return an object with the policies' ``predict`` (a
    Stable-Baselines3 model wrapper, for instance)."""
    if not name.isidentifier() or name in HAND_WRITTEN:
        raise ValueError(f"cannot register a loader named {name!r}")
    if isinstance(loader, str):
        _check_entry_point(loader)
    elif not callable(loader):
        raise TypeError(f"the loader of {name!r} must be a callable or 'module:function', got {loader!r}")
    LOADERS[name] = loader


def known_policies() -> list[str]:
    return [*HAND_WRITTEN, *(f"{n}=..." for n in LOADERS)]


def _parse_value(name: str, key: str, text: str, kind: type):
    try:
        return kind(text)
    except ValueError:
        raise ValueError(f"policy {name!r}: {key}={text!r} is not a valid {kind.__name__}") from None


def unlabelled(spec: str) -> tuple[str | None, str]:
    """(label, spec) of a hand-written policy under a name of its own, ``LABEL=NAME[:options]``
    (``plan5=info-greedy:horizon=5``: two variants of one policy in one evaluation); (None, spec)
    for any other spec (``NAME=PATH`` of a model among them)."""
    head = spec.partition(":")[0]
    label, eq, rest = spec.partition("=")
    named = rest.partition(":")[0].strip()
    if eq and "=" in head and (named in HAND_WRITTEN or named in TRACK_POLICIES) and label.strip() not in LOADERS:
        if not label.strip():
            raise ValueError(f"an empty label in {spec!r}")
        return label.strip(), rest.strip()
    return None, spec


def split_policy_list(text: str) -> list[str]:
    """The specs of a comma-separated list (the CLI's ``--policies``): a piece ``key=value``
    whose key is an option of the hand-written policy before it continues that policy's options
    (``fixed,lookahead:horizon=5,corridor=1,greedy`` is three policies; so is
    ``fixed,bound=lookahead:horizon=5,corridor=1,greedy``), every other piece is a spec of its
    own."""
    specs: list[str] = []
    for piece in (p.strip() for p in text.split(",")):
        if not piece:
            continue
        key, eq, _ = piece.partition("=")
        if eq and specs:
            last = unlabelled(specs[-1])[1]
            if ":" in last.partition("=")[0]:
                name = last.partition(":")[0]
                keys = {*HAND_WRITTEN.get(name, ("", {}))[1], *TRACK_POLICIES.get(name, ("", {}))[1]}
                if (name in HAND_WRITTEN or name in TRACK_POLICIES) and (key in keys or key == "config"):
                    specs[-1] += "," + piece
                    continue
        specs.append(piece)
    return specs


def make_policy(spec: str, env):
    """A policy for ``env`` from a spec: ``NAME`` or ``NAME:key=value[,key=value...]`` for the
    hand-written ones (``fixed:period=20``, ``random:seed=3``, ``greedy:margin=0.3``,
    ``greedy:config=PATH``: the parameters a policy config holds, :mod:`agents.policies.policy_config`),
    the same under a label of its own (``LABEL=NAME:options``, :func:`unlabelled`), ``NAME=ARG`` for
    a registered loader. Unknown names or keys are a ValueError listing the known ones."""
    spec = unlabelled(spec.strip())[1]
    head, sep, rest = spec.partition("=")
    if sep and ":" not in head:  # NAME=ARG
        if head not in LOADERS:
            raise ValueError(f"unknown policy {head!r} in {spec!r}; known: {', '.join(known_policies())}")
        policy = load_entry_point(LOADERS[head])(env, rest)
        if policy is None or not callable(getattr(policy, "predict", None)):
            raise TypeError(f"the loader of {head!r} returned {policy!r}, not a policy with predict()")
        return policy
    _, cls, kwargs = policy_class(spec, env)
    return cls(env, **kwargs)


def policy_class(spec: str, env) -> tuple[str, type, dict[str, Any]]:
    """(name, class, keyword arguments) of the hand-written policy ``spec`` names for ``env``
    (``NAME[:options]``, options as :func:`make_policy` takes them, ``config=PATH`` among them), not
    built: what the tuner (:mod:`agents.tuning`) starts from."""
    spec = unlabelled(spec.strip())[1]
    name, _, options = spec.partition(":")
    table = TRACK_POLICIES if hasattr(getattr(env.unwrapped, "core", None), "track_actions") else HAND_WRITTEN
    if name not in table:
        known = known_policies() if table is HAND_WRITTEN else list(table) + list(LOADERS)
        raise ValueError(f"unknown policy {name!r} for {getattr(env.spec, 'id', 'this environment')}; known: "
                         f"{', '.join(known)}")
    entry_point, keys = table[name]
    cls = load_entry_point(entry_point)
    kwargs: dict[str, Any] = {}
    config = None
    for item in filter(None, (s.strip() for s in options.split(","))):
        key, eq, text = item.partition("=")
        if eq and key == "config":
            if config is not None:
                raise ValueError(f"policy {name!r}: config= given twice")
            config = text.strip()
            continue
        if not eq or key not in keys:
            raise ValueError(f"policy {name!r}: bad option {item!r}; known options: "
                             f"{', '.join([*(f'{k}=<{t.__name__}>' for k, (_, t) in keys.items()), 'config=<path>'])}")
        kwarg, kind = keys[key]
        kwargs[kwarg] = _parse_value(name, key, text, kind)
    if config is not None:
        from .policy_config import config_kwargs

        from_file = config_kwargs(name, cls, env, config)
        both = sorted(set(from_file) & set(kwargs))
        if both:
            raise ValueError(f"policy {name!r}: {', '.join(both)} given both in the spec and in config={config}: "
                             f"one source per number")
        kwargs.update(from_file)
    return name, cls, kwargs


__all__ = ["HAND_WRITTEN", "TRACK_POLICIES", "LOADERS", "flag", "known_policies", "load_entry_point", "make_policy",
           "policy_class", "register_loader",
           "split_policy_list", "unlabelled"]
