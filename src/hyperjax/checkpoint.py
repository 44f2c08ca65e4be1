"""Checkpoints of the whole `TrainState` pytree with orbax's CheckpointManager."""

from __future__ import annotations

from pathlib import Path

import jax
import orbax.checkpoint as ocp


class LayoutError(ValueError):
    """A checkpoint whose state pytree has other leaves than the state it is restored into."""


def _paths(tree, is_leaf=None) -> set[str]:
    flat = jax.tree_util.tree_flatten_with_path(tree, is_leaf=is_leaf)[0]
    return {jax.tree_util.keystr(path, simple=True, separator=".") for path, _ in flat}


class Checkpointer:
    """Atomic saves every few chunks, keeping the last `keep`; `restore` into a like-shaped state."""

    def __init__(self, directory: Path, keep: int = 3):
        self.manager = ocp.CheckpointManager(
            Path(directory).absolute(), options=ocp.CheckpointManagerOptions(max_to_keep=keep, create=True),
            item_handlers=ocp.StandardCheckpointHandler())

    def save(self, step: int, state) -> None:
        self.manager.save(step, args=ocp.args.StandardSave(state))

    def latest_step(self) -> int | None:
        return self.manager.latest_step()

    def restore(self, like, step: int | None = None):
        """The state saved at `step` (default: the latest), shaped like `like`; LayoutError if its leaves
        differ from `like`'s (a checkpoint written by a version of hyperjax whose training state differs)."""
        step = self.manager.latest_step() if step is None else step
        metadata = self.manager.item_metadata(step).tree  # nested dicts/lists of per-array entries
        saved = _paths(metadata, lambda x: x is not None and not isinstance(x, dict | list | tuple))
        wanted = _paths(like)
        if saved != wanted:
            differ = sorted(saved ^ wanted)
            raise LayoutError(f"checkpoint {step} in {self.manager.directory} was written with a different training "
                              f"state layout (another hyperjax version?): {len(differ)} leaves differ, e.g. "
                              f"{', '.join(differ[:4])}")
        return self.manager.restore(step, args=ocp.args.StandardRestore(like))

    def close(self) -> None:
        self.manager.wait_until_finished()
        self.manager.close()
