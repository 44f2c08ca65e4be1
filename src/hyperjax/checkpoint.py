"""Checkpoints of the whole `TrainState` pytree with orbax's CheckpointManager."""

from __future__ import annotations

from pathlib import Path

import orbax.checkpoint as ocp


class Checkpointer:
    """Atomic saves every few chunks, keeping the last `keep`; `restore` into a like-shaped state."""

    def __init__(self, directory: Path, keep: int = 3):
        self.manager = ocp.CheckpointManager(
            Path(directory).absolute(), options=ocp.CheckpointManagerOptions(max_to_keep=keep, create=True))

    def save(self, step: int, state) -> None:
        self.manager.save(step, args=ocp.args.StandardSave(state))

    def latest_step(self) -> int | None:
        return self.manager.latest_step()

    def restore(self, like, step: int | None = None):
        step = self.manager.latest_step() if step is None else step
        return self.manager.restore(step, args=ocp.args.StandardRestore(like))

    def close(self) -> None:
        self.manager.wait_until_finished()
        self.manager.close()
