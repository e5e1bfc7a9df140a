"""Many devices and many hosts through JAX's own runtime.

One 1-D :class:`jax.sharding.Mesh` over every device of every process, axis :data:`AXIS`.
The trainer shards the environment batch and the replay buffer's environment axis over it
and replicates the learner; one device is a mesh of one, on the same code path. Several
processes join through :func:`jax.distributed.initialize` (:func:`initialize`); each then
sees the global device list, runs the same program, and only process 0 writes files
(:func:`is_primary`).
"""

from __future__ import annotations

import os
from typing import Any

import jax
import numpy as np
from jax.experimental import multihost_utils
from jax.sharding import Mesh, NamedSharding, PartitionSpec

#: Name of the mesh axis that the environments (and replay columns) are split over.
AXIS = "data"

#: Environment variables read by :func:`initialize` where an argument is not given.
ENV_COORDINATOR = "JAX_COORDINATOR_ADDRESS"
ENV_NUM_PROCESSES = "JAX_NUM_PROCESSES"
ENV_PROCESS_ID = "JAX_PROCESS_ID"


def _env_int(name: str) -> int | None:
    text = os.environ.get(name)
    if text is None or text == "":
        return None
    try:
        return int(text)
    except ValueError:
        raise ValueError(f"environment variable {name}={text!r} must be an integer") from None


def initialize(
    coordinator: str | None = None,
    num_processes: int | None = None,
    process_id: int | None = None,
) -> bool:
    """Join a multi-process run with :func:`jax.distributed.initialize`.

    Call before any other JAX work in the process. Arguments not given are read from
    ``JAX_COORDINATOR_ADDRESS``, ``JAX_NUM_PROCESSES`` and ``JAX_PROCESS_ID``.

    Args:
        coordinator: ``HOST:PORT`` of process 0's coordinator service.
        num_processes: processes in the run, ``>= 1``.
        process_id: this process, ``0 <= process_id < num_processes``.

    Returns:
        ``True`` if the runtime was initialised, ``False`` when nothing asks for several
        processes (no coordinator and no process count given anywhere).

    Raises:
        ValueError: a partial or inconsistent set of values, naming the missing one.
    """
    coordinator = coordinator or os.environ.get(ENV_COORDINATOR) or None
    if num_processes is None:
        num_processes = _env_int(ENV_NUM_PROCESSES)
    if process_id is None:
        process_id = _env_int(ENV_PROCESS_ID)
    if coordinator is None and num_processes is None and process_id is None:
        return False
    missing = [
        name
        for name, value in (
            ("--coordinator", coordinator),
            ("--num-processes", num_processes),
            ("--process-id", process_id),
        )
        if value is None
    ]
    if missing:
        raise ValueError(
            f"a multi-process run needs --coordinator HOST:PORT, --num-processes N and "
            f"--process-id I (or {ENV_COORDINATOR}, {ENV_NUM_PROCESSES}, {ENV_PROCESS_ID}); "
            f"missing {', '.join(missing)}"
        )
    assert num_processes is not None and process_id is not None
    if ":" not in coordinator:
        raise ValueError(f"--coordinator={coordinator!r} must look like HOST:PORT")
    if num_processes < 1:
        raise ValueError(f"--num-processes={num_processes} must be >= 1")
    if not 0 <= process_id < num_processes:
        raise ValueError(
            f"--process-id={process_id} must be in [0, {num_processes}) for "
            f"--num-processes={num_processes}"
        )
    jax.distributed.initialize(
        coordinator_address=coordinator, num_processes=num_processes, process_id=process_id
    )
    return True


def make_mesh(devices: list[jax.Device] | None = None) -> Mesh:
    """A 1-D mesh (axis :data:`AXIS`) over ``devices`` (default: every device of every
    process, in JAX's global order)."""
    return Mesh(np.asarray(devices if devices is not None else jax.devices()), (AXIS,))


def replicated(mesh: Mesh) -> NamedSharding:
    """The sharding of a value held whole by every device of ``mesh``."""
    return NamedSharding(mesh, PartitionSpec())


def is_primary() -> bool:
    """Whether this process writes the run's files (process 0)."""
    return jax.process_index() == 0


def barrier(name: str) -> None:
    """Wait until every process reaches the barrier ``name`` (nothing with one process)."""
    if jax.process_count() > 1:
        multihost_utils.sync_global_devices(name)


def to_host(tree: Any) -> Any:
    """NumPy copies of the arrays of ``tree``.

    Fully addressable arrays are copied whole; others (held across processes) must be
    replicated, and this process's first shard is the whole value.
    """

    def get(x: Any) -> Any:
        if not isinstance(x, jax.Array):
            return x
        if x.is_fully_addressable:
            return np.asarray(x)
        if not x.sharding.is_fully_replicated:
            raise ValueError(
                f"to_host: an array of shape {x.shape} is split across processes; "
                "only replicated values can be read on one host"
            )
        return np.asarray(x.addressable_data(0))

    return jax.tree.map(get, tree)


def check_divisible(num_envs: int, batch_size: int, devices: int) -> None:
    """Refuse an environment batch or minibatch that the devices cannot share evenly.

    Raises:
        ValueError: naming ``loop.num_envs`` or ``dqn.batch_size``.
    """
    for name, value in (("loop.num_envs", num_envs), ("dqn.batch_size", batch_size)):
        if value % devices:
            raise ValueError(
                f"{name}={value} must be a multiple of the {devices} devices in use "
                f"(each device takes {name} / {devices})"
            )
