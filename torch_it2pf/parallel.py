"""Independent experiment runs (folds, candidates, seeds) as Ray tasks, or serially.

:func:`parallel_map` runs ``fn(item)`` for every item and returns the results in order. With
:class:`RayConfig` defaults it starts a local Ray in this process (one worker per core) the first
time it is needed; ``address`` (or the ``RAY_ADDRESS`` environment variable) joins a running
cluster instead; ``off=True`` runs serially here. Every run, serial or remote, executes with
``threads`` torch threads (default 1), so a Ray run gives the same numbers as the serial one:
each task is a pure function of its item.

Ray is the optional extra ``pip install 'torch-it2pf[ray]'``. Without it, the default (no
address) runs serially and says so once; an explicit address is an error.

Multi-node, for a cluster that is not this machine (every node needs the same environment: this
package, its data paths, the same Python and torch)::

    ray start --head --port 6379                      # on the head node
    ray start --address HEAD_IP:6379                  # on every worker node
    python -m torch_it2pf.training.cross_validation trainers/defaults_cv.json \\
        --ray.address HEAD_IP:6379                    # on the head node (or RAY_ADDRESS=...)

The driver loads the datasets and ships them to the tasks through Ray's object store; each task
fits or runs on one worker core and sends back its metrics; files (checkpoints, results) are
written by the driver only.
"""

from __future__ import annotations

import os
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

import torch

__all__ = ["RayConfig", "parallel_map"]

_NOTICE_SHOWN = False


@dataclass(frozen=True)
class RayConfig:
    """Where :func:`parallel_map` runs its tasks.

    Attributes:
        address: a running Ray cluster (``host:port`` or ``auto``); None: ``RAY_ADDRESS`` if set,
            else a local Ray started in this process.
        off: run serially in this process.
        num_cpus: CPUs of the local Ray (default: all of this machine's); ignored with an
            address.
        threads: torch threads per task (serial runs too).
    """

    address: str | None = None
    off: bool = False
    num_cpus: int | None = None
    threads: int = 1

    def __post_init__(self) -> None:
        if self.threads < 1:
            raise ValueError(f"threads must be >= 1, got {self.threads}")
        if self.num_cpus is not None and self.num_cpus < 1:
            raise ValueError(f"ray num_cpus must be >= 1, got {self.num_cpus}")


def _call(fn: Callable[[Any], Any], item: Any, threads: int) -> Any:
    before = torch.get_num_threads()
    torch.set_num_threads(threads)
    try:
        return fn(item)
    finally:
        torch.set_num_threads(before)


def _ray(config: RayConfig):
    """The ``ray`` module, initialised per ``config``; None where the run goes serial."""
    global _NOTICE_SHOWN
    address = config.address or os.environ.get("RAY_ADDRESS")
    try:
        import ray
    except ImportError as err:
        if address:
            raise ValueError(
                f"--ray.address {address} needs Ray: pip install 'torch-it2pf[ray]'"
            ) from err
        if not _NOTICE_SHOWN:
            print(
                "Ray is not installed (pip install 'torch-it2pf[ray]'): running serially",
                flush=True,
            )
            _NOTICE_SHOWN = True
        return None
    if not ray.is_initialized():
        if address:
            ray.init(address=address, log_to_driver=False)
        else:
            ray.init(
                num_cpus=config.num_cpus or os.cpu_count(),
                include_dashboard=False,
                log_to_driver=False,
            )
    return ray


def parallel_map(
    fn: Callable[[Any], Any], items: Sequence[Any], config: RayConfig | None = None
) -> list[Any]:
    """``[fn(item) for item in items]``, as Ray tasks unless ``config.off``.

    Args:
        fn: a picklable function of one item (a module-level function or a partial of one);
            what it returns travels back through Ray's object store.
        items: the independent inputs, e.g. ``(data, spec, held_out_episode)`` tuples.
        config: where to run (default :class:`RayConfig`: a local Ray).

    Returns:
        The results, in the order of ``items``.
    """
    config = config or RayConfig()
    items = list(items)
    ray = None if config.off or len(items) < 2 else _ray(config)
    if ray is None:
        return [_call(fn, item, config.threads) for item in items]
    task = ray.remote(num_cpus=1)(_call)
    shared = ray.put(fn)
    return ray.get([task.remote(shared, item, config.threads) for item in items])
