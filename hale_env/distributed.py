"""Ray for users who outgrow one process: independent pieces of work (evaluation episodes, the
flights of a Monte Carlo reproduction) as Ray tasks, gathered back in their local order.

``ray_map(fn, items, address=None, progress=None)`` calls ``fn(item)`` for every item in Ray
workers and returns the results in the order of ``items``, exactly what ``[fn(x) for x in
items]`` returns: each item's result depends on the item alone (its seed), never on which worker
ran it or in what order, so a run through Ray gives the local run's numbers bit for bit
(``tests/test_distributed.py``). ``progress`` (a tqdm bar) advances as results arrive.

``address=None`` starts a local Ray (one worker per core) unless this process is already
connected; ``address="auto"`` joins the cluster a ``ray start --head`` made on this machine, and
``"ray://HOST:10001"`` or ``"HOST:6379"`` one elsewhere (see the README's "Scaling out"). The
workers import the installed ``hale_env`` (and ``agents``): install the package, not a path, on
every machine of a cluster.

Ray is the optional extra ``[ray]``; without it, asking for Ray is an ImportError that says how
to install it.
"""

from __future__ import annotations

import os
from typing import Any, Callable, Iterable, Sequence


def _ray():
    try:
        import ray
    except ImportError as exc:  # pragma: no cover  (the extra is installed where the tests run)
        raise ImportError("Ray is not installed: pip install 'hale-env[ray]' (or pip install 'ray>=2.60')") from exc
    return ray


def connect(address: str | None = None, num_cpus: int | None = None) -> None:
    """Connect this process to Ray: the running connection if there is one, else a local Ray
    (``address=None``: ``num_cpus`` workers, default the cores) or the cluster at ``address``.
    Workers inherit this process's environment variables that numba and the libraries read."""
    ray = _ray()
    if ray.is_initialized():
        return
    env = {k: v for k, v in os.environ.items() if k.startswith(("NUMBA_", "OMP_", "PYTHONHASHSEED"))}
    # one numba thread per worker: the parallelism is the workers'
    env.setdefault("NUMBA_NUM_THREADS", "1")
    kwargs: dict[str, Any] = {"runtime_env": {"env_vars": env}, "log_to_driver": False,
                              "include_dashboard": False, "configure_logging": False}
    if address is None:
        ray.init(num_cpus=num_cpus or os.cpu_count(), **kwargs)
    else:
        ray.init(address=address, **kwargs)


def _call(fn, item):
    return fn(item)


def ray_map(fn: Callable[[Any], Any], items: Iterable[Any], address: str | None = None,
            progress=None, weights: Sequence[int] | None = None, num_cpus: int | None = None) -> list[Any]:
    """``[fn(x) for x in items]`` computed in Ray tasks, in the order of ``items``; ``progress``
    advances by ``weights[k]`` (default 1) as item k's result arrives."""
    ray = _ray()
    connect(address, num_cpus)
    items = list(items)
    remote = ray.remote(num_cpus=1, max_retries=0)(_call)
    fn_ref = ray.put(fn)
    refs = [remote.remote(fn_ref, x) for x in items]
    index = {ref: k for k, ref in enumerate(refs)}
    out: list[Any] = [None] * len(refs)
    pending: Sequence = refs
    while pending:
        done, pending = ray.wait(list(pending), num_returns=1)
        for ref in done:
            out[index[ref]] = ray.get(ref)  # a task's exception is raised here, with its traceback
            if progress is not None:
                progress.update(1 if weights is None else weights[index[ref]])
    return out


__all__ = ["connect", "ray_map"]
