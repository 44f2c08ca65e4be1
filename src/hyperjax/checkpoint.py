"""Checkpoints of the whole `TrainState` pytree with orbax's CheckpointManager, each verified by checksums.

Orbax writes a step atomically (a temporary folder renamed when complete) but keeps no checksums of the
array data, so a checkpoint damaged later restores without complaint. Each save therefore ends by writing
`MANIFEST` into the step's folder: the size and SHA-256 of every file orbax wrote. A step is *intact* when
every file matches its manifest. A step without one (written by an older hyperjax, or the process died
between orbax's commit and the manifest) is complete as far as orbax knows but `UNVERIFIED`.
"""

from __future__ import annotations

import hashlib
import json
import os
from pathlib import Path

import jax
import orbax.checkpoint as ocp

MANIFEST = "hyperjax_sha256.json"
UNVERIFIED = "it has no checksum manifest (an older hyperjax wrote it, or its save was cut short)"


class LayoutError(ValueError):
    """A checkpoint whose state pytree has other leaves than the state it is restored into."""


class CheckpointWriteError(OSError):
    """A save that the filesystem refused (full disk, permissions); the message is one line."""


def _leaves(tree, is_leaf=None) -> dict:
    """{dotted path: leaf} of `tree`."""
    flat = jax.tree_util.tree_flatten_with_path(tree, is_leaf=is_leaf)[0]
    return {jax.tree_util.keystr(path, simple=True, separator="."): leaf for path, leaf in flat}


def _paths(tree, is_leaf=None) -> set[str]:
    return set(_leaves(tree, is_leaf))


def _is_array_metadata(x) -> bool:
    return x is not None and not isinstance(x, dict | list | tuple)


def _os_error(e: BaseException) -> OSError | None:
    """The OSError behind `e` (orbax and tensorstore wrap the filesystem's errors), if any."""
    seen = set()
    while e is not None and id(e) not in seen:
        if isinstance(e, OSError):
            return e
        seen.add(id(e))
        e = e.__cause__ or e.__context__
    return None


def file_digests(folder: Path) -> dict[str, list]:
    """{path relative to `folder`: [size, sha256 hex]} of every file under `folder` except the manifest."""
    digests = {}
    for f in sorted(Path(folder).rglob("*")):
        if f.is_file() and f.name != MANIFEST:
            h = hashlib.sha256()
            with open(f, "rb") as fh:
                for block in iter(lambda: fh.read(1 << 20), b""):
                    h.update(block)
            digests[str(f.relative_to(folder))] = [f.stat().st_size, h.hexdigest()]
    return digests


class Checkpointer:
    """Synchronous, verified saves every few chunks, keeping the last `keep`; `restore` into a like-shaped state.
    With several processes every one saves its shards; only the one with `manifest` (process 0) writes the
    checksums, once orbax has committed the step."""

    def __init__(self, directory: Path, keep: int = 3, manifest: bool = True):
        self.directory = Path(directory).absolute()
        self.manifest = manifest
        self.manager = ocp.CheckpointManager(
            self.directory, item_handlers=ocp.StandardCheckpointHandler(),
            options=ocp.CheckpointManagerOptions(max_to_keep=keep, create=True, enable_async_checkpointing=False))

    def save(self, step: int, state) -> None:
        """Save `state` as `step` and its manifest; CheckpointWriteError if the filesystem refuses."""
        try:
            self.manager.save(step, args=ocp.args.StandardSave(state))
            self.manager.wait_until_finished()
            if not self.manifest:
                return
            folder = self.step_folder(step)
            tmp = folder / (MANIFEST + ".tmp")
            tmp.write_text(json.dumps(file_digests(folder)))
            os.replace(tmp, folder / MANIFEST)
        except Exception as e:
            cause = _os_error(e)
            if cause is None:
                raise
            raise CheckpointWriteError(cause.errno, f"saving checkpoint {step} in {self.directory} failed: "
                                                    f"{cause.strerror or cause}") from None

    def steps(self) -> list[int]:
        return sorted(self.manager.all_steps())

    def latest_step(self) -> int | None:
        return self.manager.latest_step()

    def step_folder(self, step: int) -> Path:
        return self.directory / str(step)

    def verify(self, step: int) -> str | None:
        """None if checkpoint `step` matches its manifest, `UNVERIFIED` if it has none, else why not (one line)."""
        folder = self.step_folder(step)
        try:
            expected = json.loads((folder / MANIFEST).read_text())
        except FileNotFoundError:
            return UNVERIFIED
        except (OSError, ValueError):
            return "its checksum manifest is unreadable"
        actual = file_digests(folder)
        if not isinstance(expected, dict):
            return "its checksum manifest is unreadable"
        for name, entry in expected.items():
            if name not in actual:
                return f"{name} is missing"
            if actual[name][0] != entry[0]:
                return f"{name} is truncated or extended ({actual[name][0]} bytes, {entry[0]} written)"
            if actual[name][1] != entry[1]:
                return f"{name} fails its checksum"
        return None

    def check_layout(self, like, step: int) -> None:
        """LayoutError if checkpoint `step`'s leaves differ from `like`'s (another hyperjax version's state)."""
        saved = set(self.saved_shapes(step))
        wanted = _paths(like)
        if saved != wanted:
            differ = sorted(saved ^ wanted)
            raise LayoutError(f"checkpoint {step} in {self.directory} was written with a different training "
                              f"state layout (another hyperjax version?): {len(differ)} leaves differ, e.g. "
                              f"{', '.join(differ[:4])}")

    def saved_shapes(self, step: int) -> dict[str, tuple]:
        """{dotted leaf path: shape} of checkpoint `step`, from its metadata (no array data is read)."""
        metadata = self.manager.item_metadata(step).tree  # nested dicts/lists of per-array entries
        return {k: tuple(getattr(v, "shape", ())) for k, v in _leaves(metadata, _is_array_metadata).items()}

    def mismatched_shape(self, like, step: int) -> str | None:
        """None if checkpoint `step`'s arrays have `like`'s shapes, else the first that differs (one line)."""
        saved = self.saved_shapes(step)
        for path, want in _leaves(like).items():
            if path in saved and saved[path] != tuple(want.shape):
                return f"{path} has shape {saved[path]} where the config gives {tuple(want.shape)}"
        return None

    def restore(self, like, step: int | None = None):
        """The state saved at `step` (default: the latest), shaped like `like`; LayoutError if its leaves
        differ from `like`'s. Verification is the caller's (`verify`)."""
        step = self.manager.latest_step() if step is None else step
        self.check_layout(like, step)
        return self.manager.restore(step, args=ocp.args.StandardRestore(like))

    def close(self) -> None:
        self.manager.wait_until_finished()
        self.manager.close()
