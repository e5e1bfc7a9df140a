"""Orbax checkpoints of a run: the best evaluated parameters and the latest resumable state.

A run directory holds ``config.json`` and one folder per stage (``stage0-front``, ...), each
with ``best/`` (the online parameters whose evaluation scored highest, with their metrics)
and ``latest/`` (everything needed to resume: online and target parameters, optimiser state,
counters and RNG; not the replay buffer, which refills after a resume). Orbax writes each
checkpoint to a temporary folder and renames it when complete, so a crash mid-save never
leaves a half-written ``best`` in place of the previous one.
"""

from __future__ import annotations

import json
import pathlib
from typing import Any

import jax
import orbax.checkpoint as ocp

from bipedrl import config as config_lib


class CheckpointError(ValueError):
    """A run directory or checkpoint is missing, damaged or belongs to something else."""


def stage_dir(run_dir: pathlib.Path, index: int, task: str) -> pathlib.Path:
    """Folder of stage ``index`` of a run."""
    return pathlib.Path(run_dir) / f"stage{index}-{task}"


def _manager(path: pathlib.Path, keep: int, read_only: bool = False) -> ocp.CheckpointManager:
    options = ocp.CheckpointManagerOptions(
        max_to_keep=keep, create=not read_only, enable_async_checkpointing=False
    )
    return ocp.CheckpointManager(path.absolute(), options=options)


class StageCheckpoints:
    """The ``best`` and ``latest`` checkpoints of one stage.

    Args:
        path: the stage folder.
        read_only: open ``best`` alone, creating and changing nothing (a shipped policy in an
            installed package); saving and :meth:`restore_latest` are then refused.
    """

    def __init__(self, path: pathlib.Path, read_only: bool = False):
        self.path = pathlib.Path(path)
        try:
            self._best = _manager(self.path / "best", keep=1, read_only=read_only)
            self._latest = None if read_only else _manager(self.path / "latest", keep=2)
        except Exception as e:  # Orbax reads the folders' metadata on opening.
            raise CheckpointError(f"{self.path}: cannot open the checkpoints ({e!r})") from e

    def _writable_latest(self) -> ocp.CheckpointManager:
        if self._latest is None:
            raise CheckpointError(f"{self.path}: opened read-only; latest is not available")
        return self._latest

    def save_best(self, step: int, params: Any, meta: dict[str, Any]) -> None:
        """Replace the best parameters (the caller decides that the score is higher)."""
        _save(self._best, step, "params", params, meta)

    def save_latest(self, step: int, state: Any, meta: dict[str, Any]) -> None:
        """Write a resumable checkpoint at ``step`` transitions."""
        _save(self._writable_latest(), step, "state", state, meta)

    def best_meta(self) -> dict[str, Any] | None:
        """Metrics of the saved best parameters, or ``None`` when there are none yet."""
        step = self._best.latest_step()
        if step is None:
            return None
        return self._restore(self._best, step, meta=ocp.args.JsonRestore())["meta"]

    def restore_best(self, like: Any) -> tuple[Any, dict[str, Any]]:
        """The best parameters (shaped like ``like``) and their metrics."""
        step = self._best.latest_step()
        if step is None:
            raise CheckpointError(f"{self.path / 'best'}: no best checkpoint saved yet")
        out = self._restore(
            self._best,
            step,
            params=ocp.args.StandardRestore(_abstract(like)),
            meta=ocp.args.JsonRestore(),
        )
        return out["params"], out["meta"]

    def restore_latest(self, like: Any) -> tuple[Any, dict[str, Any]] | None:
        """The latest resumable state (shaped like ``like``) and its metadata, if any."""
        latest = self._writable_latest()
        step = latest.latest_step()
        if step is None:
            return None
        out = self._restore(
            latest,
            step,
            state=ocp.args.StandardRestore(_abstract(like)),
            meta=ocp.args.JsonRestore(),
        )
        return out["state"], out["meta"]

    def _restore(self, manager: ocp.CheckpointManager, step: int, **items: Any) -> Any:
        try:
            return manager.restore(step, args=ocp.args.Composite(**items))
        except Exception as e:  # Orbax raises many types for damaged or foreign folders.
            raise CheckpointError(
                f"{manager.directory}/{step}: cannot restore this checkpoint "
                f"({type(e).__name__}: {str(e).splitlines()[0] if str(e) else ''})"
            ) from e

    def close(self) -> None:
        """Release Orbax's resources."""
        self._best.close()
        if self._latest is not None:
            self._latest.close()


def _save(
    manager: ocp.CheckpointManager, step: int, name: str, tree: Any, meta: dict[str, Any]
) -> None:
    """Write ``tree`` (as item ``name``) and ``meta`` at ``step`` and wait until it is on disk."""
    items = {name: ocp.args.StandardSave(tree), "meta": ocp.args.JsonSave(meta)}
    manager.save(step, args=ocp.args.Composite(**items), force=True)
    manager.wait_until_finished()


def _abstract(tree: Any) -> Any:
    return jax.tree.map(ocp.utils.to_shape_dtype_struct, tree)


def read_config(run_dir: pathlib.Path) -> config_lib.TrainConfig:
    """The ``config.json`` of a run directory, validated."""
    path = pathlib.Path(run_dir) / "config.json"
    if not path.is_file():
        raise CheckpointError(f"{run_dir}: not a bipedrl run directory (no config.json)")
    try:
        return config_lib.from_json(path.read_text())
    except (ValueError, json.JSONDecodeError) as e:
        raise CheckpointError(f"{path}: not a valid bipedrl config ({e})") from e
