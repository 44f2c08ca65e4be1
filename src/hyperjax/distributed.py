"""One run over several processes (hosts) on JAX's own distributed runtime.

    hyperjax run EXP --coordinator HOST:PORT --num-processes N --process-id I     (on each host, I = 0..N-1)
    srun hyperjax run EXP                     (SLURM: the job's tasks are the processes; Open MPI: mpirun)

`join` calls `jax.distributed.initialize`; from then on `jax.devices()` lists every process's devices and the
one-axis mesh of parallel.py spans them all, so members (or envs) are split over all processes' devices and
XLA inserts the cross-process collectives (on CPU through gloo). Every process runs the same host loop on the
same (replicated) per-chunk metrics; decisions that depend on a process's own clock or signals (save now, stop
now) are agreed (`agree`) so that every process takes them together. Only process 0 writes the run directory
(config.json, metrics.csv, TensorBoard, summary.json, plots, the checkpoints' checksum manifests); every
process writes its own shards of each orbax checkpoint, which orbax commits once.

Failures. A peer that dies makes the next collective fail at once (gloo: connection closed by peer): the
survivors name the processes that did not report at the failed chunk (`missing`, through the runtime's key-value
store) and exit. JAX's runtime aborts a process outright (SIGABRT, no Python exception) when peers do not join
within `join_timeout` or stop sending heartbeats; the CLI therefore runs a distributed training as a child it
supervises (`supervise`), which turns such an abort into one line and an exit code.
"""

from __future__ import annotations

import codecs
import os
import signal
import subprocess
import sys
import time
from dataclasses import dataclass

import numpy as np

EXIT_LOST = 4  # a peer process was lost (died, never joined, stopped responding)
CHILD_ENV = "HYPERJAX_DISTRIBUTED_CHILD"
JOINED = "hyperjax: joined "  # the child's line once every process has joined (the supervisor watches for it)


class DistributedError(RuntimeError):
    """Distributed settings that cannot be used (arguments that do not go together); the message is one line."""


@dataclass(frozen=True)
class Cluster:
    """Where the processes meet: explicit (`coordinator`, `num_processes`, `process_id`), or `detected` from
    the environment of a SLURM job or an Open MPI launch (jax reads the rest itself)."""

    coordinator: str | None = None
    num_processes: int | None = None
    process_id: int | None = None
    detected: str | None = None  # "SLURM" / "Open MPI"

    def describe(self) -> str:
        if self.detected:
            return f"the {self.detected} job's processes"
        return f"{self.num_processes} processes at {self.coordinator}"


def cluster(coordinator: str | None, num_processes: int | None, process_id: int | None,
            environ=os.environ) -> Cluster | None:
    """The cluster the arguments name (all three, or none), else the one a SLURM job or Open MPI launch with
    more than one task describes, else None (a single-process run)."""
    given = [coordinator is not None, num_processes is not None, process_id is not None]
    if any(given):
        if not all(given):
            raise DistributedError("--coordinator, --num-processes and --process-id go together")
        host, _, port = coordinator.rpartition(":")
        if not host or not port.isdigit() or not 0 < int(port) < 65536:
            raise DistributedError(f"invalid value for --coordinator={coordinator!r}: expected HOST:PORT")
        if num_processes < 1 or not 0 <= process_id < num_processes:
            raise DistributedError(f"invalid value for --process-id={process_id}: must be in 0..{num_processes - 1}")
        return Cluster(coordinator, num_processes, process_id)
    if int(environ.get("SLURM_NTASKS", "1") or 1) > 1 and "SLURM_JOB_ID" in environ:
        return Cluster(detected="SLURM")
    if int(environ.get("OMPI_COMM_WORLD_SIZE", "1") or 1) > 1:
        return Cluster(detected="Open MPI")
    return None


def join(c: Cluster, join_timeout: int = 300, heartbeat_timeout: int = 60) -> None:
    """Join the processes of `c` (before any other JAX call of this process). On CPU the collectives are
    gloo's. The runtime aborts this process if the others have not joined within `join_timeout` seconds."""
    import jax

    jax.config.update("jax_cpu_collectives_implementation", "gloo")
    jax.distributed.initialize(c.coordinator, c.num_processes, c.process_id, initialization_timeout=join_timeout,
                               heartbeat_timeout_seconds=heartbeat_timeout)
    print(f"{JOINED}process {jax.process_index()} of {jax.process_count()}, {jax.local_device_count()} local "
          f"of {jax.device_count()} {jax.devices()[0].platform} device(s)", file=sys.stderr, flush=True)


def process_count() -> int:
    import jax

    return jax.process_count()


def is_writer() -> bool:
    """Whether this process writes the run directory (process 0, or the only one)."""
    import jax

    return jax.process_index() == 0


def barrier(name: str) -> None:
    """Wait until every process has come here (a no-op for one process)."""
    if process_count() > 1:
        from jax.experimental import multihost_utils

        multihost_utils.sync_global_devices(name)


def agree(stop_requested: bool, save_if_stopping: bool, save_if_going_on: bool) -> tuple[bool, bool]:
    """(save, stop), the same on every process: stop if any process was asked to; save as process 0's save
    policy says for that outcome (its clock decides, so that every process writes the same checkpoints)."""
    if process_count() == 1:
        return (save_if_stopping if stop_requested else save_if_going_on), stop_requested
    from jax.experimental import multihost_utils

    flags = multihost_utils.process_allgather(np.array([stop_requested, save_if_stopping, save_if_going_on]))
    stop = bool(np.any(flags[:, 0]))
    return bool(flags[0, 1] if stop else flags[0, 2]), stop


def missing(chunk: int, wait_seconds: float = 3.0) -> list[int] | None:
    """After a collective of `chunk` failed: the processes that did not report alive within `wait_seconds`
    (every survivor reports itself through the runtime's key-value store, hosted by process 0); None when that
    cannot be asked (the store is unreachable: process 0, its host, may be the one lost)."""
    import jax

    me, n = jax.process_index(), jax.process_count()
    prefix = f"hyperjax/alive_after_failure/{chunk}/"
    try:
        from jax._src import distributed  # the runtime's client: JAX exposes no public key-value API

        client = distributed.global_state.client
        client.key_value_set(f"{prefix}{me}", "1")
        deadline = time.monotonic() + wait_seconds
        while True:
            alive = {int(k.rsplit("/", 1)[-1]) for k, _ in client.key_value_dir_get(prefix)}
            if len(alive) == n or time.monotonic() > deadline:
                return [i for i in range(n) if i not in alive]
            time.sleep(0.2)
    except Exception:  # the store's errors are the runtime's own types; a jax without this client: ImportError
        return None


def lost_message(chunk: int, error: BaseException, gone: list[int] | None) -> str:
    """One line: which processes were lost at `chunk` (`gone`, see `missing`), and the failing step's error."""
    import jax

    who = ("another process (which could not be asked: process 0, the coordinator, may be the one lost)"
           if gone is None else "process(es) " + ", ".join(map(str, gone)) if gone else "a process")
    cause = " ".join(str(error).split())[:200]
    return (f"process {jax.process_index()} of {jax.process_count()}: lost {who} during chunk {chunk} ({cause}); "
            f"stopped")


def exit_now(code: int) -> None:
    """Leave at once: the runtime's shutdown would wait for lost peers, then abort."""
    sys.stdout.flush()
    sys.stderr.flush()
    os._exit(code)


# --- the supervisor -----------------------------------------------------------------------------


def _runtime_noise(line: str) -> bool:
    """The runtime's C++ log lines and abort traces (kept out of the terminal, not out of the log file)."""
    return (len(line) > 5 and line[0] in "IWEF" and line[1:5].isdigit()) or line.startswith(
        ("    @ ", "*** Check failure", "RPC: /", "Barrier result", "The tasks have crashed", "[Gloo]"))


def _segments(stream):
    """The text of the binary `stream` in pieces that end at a newline or a carriage return (a progress bar
    redraws with carriage returns), each as soon as it is complete."""
    decode, buf = codecs.getincrementaldecoder("utf-8")(errors="replace").decode, ""
    while chunk := stream.read1(4096):
        buf += decode(chunk)
        cut = max(buf.rfind("\n"), buf.rfind("\r"))
        if cut >= 0:
            head, buf = buf[:cut + 1], buf[cut + 1:]
            yield from head.splitlines(keepends=True)
    if buf:
        yield buf


def _die_with_parent() -> None:
    """In the child, before it runs: the kernel kills it when the supervisor dies (Linux; elsewhere a no-op)."""
    try:
        import ctypes

        ctypes.CDLL(None, use_errno=True).prctl(1, signal.SIGKILL)  # PR_SET_PDEATHSIG
    except (OSError, AttributeError):
        pass


def supervise(argv: list[str], c: Cluster, log_path: str, join_timeout: int) -> int:
    """Run `hyperjax run argv` as a child joined to `c`; pass its output through (the runtime's own log lines
    go to `log_path` only) and turn the runtime's aborts into one line. Returns the exit code."""
    env = {**os.environ, CHILD_ENV: "1"}
    cmd = [sys.executable, "-m", "hyperjax.cli", *argv]
    joined = False
    os.makedirs(os.path.dirname(log_path) or ".", exist_ok=True)
    with open(log_path, "a") as log, subprocess.Popen(cmd, env=env, stderr=subprocess.PIPE,
                                                      preexec_fn=_die_with_parent) as child:
        signal.signal(signal.SIGTERM, lambda *_: child.send_signal(signal.SIGTERM))  # the child saves and stops
        while True:
            try:
                for segment in _segments(child.stderr):
                    log.write(segment)
                    log.flush()
                    joined = joined or segment.startswith(JOINED)
                    if not _runtime_noise(segment):
                        sys.stderr.write(segment)
                        sys.stderr.flush()
                code = child.wait()
                break
            except KeyboardInterrupt:  # the child got the same Ctrl-C: it saves and exits; keep passing it on
                continue
    if code >= 0:
        return code
    who = f"process {c.process_id}" if c.process_id is not None else "this process"
    if not joined:
        print(f"hyperjax: {who}: not every one of {c.describe()} joined within {join_timeout} s; nothing was "
              f"trained (the runtime's log: {log_path})", file=sys.stderr)
    else:
        print(f"hyperjax: {who} was stopped by JAX's distributed runtime (signal {-code}): a peer process "
              f"stopped responding or failed; the last checkpoint is intact (the runtime's log: {log_path})",
              file=sys.stderr)
    return EXIT_LOST
