"""A run over several processes (distributed.py) with real local processes on loopback, CPU collectives (gloo):
the same parameters as one process, process 0 the only writer, a lost process reported (not hung on), a
process that never joins reported, resume on the same process count only."""

import json
import os
import signal
import socket
import subprocess
import sys
import time

import jax
import numpy as np
import pytest

from hyperjax import distributed, rundir

# 2 members, 4 chunks of 4 updates of 8 envs x 60 steps: every chunk checkpointed
RUN = ["grid_rl2", "--quiet", "--seeds", "2", "--set", "num_envs=8", "num_steps=60", "updates_per_chunk=4",
       "checkpoint_every=1", "checkpoint_min_seconds=0"]


def _env(devices: int = 1) -> dict:
    env = {k: v for k, v in os.environ.items() if k not in ("XLA_FLAGS", distributed.CHILD_ENV)}
    env["JAX_PLATFORMS"] = "cpu"
    if devices > 1:
        env["XLA_FLAGS"] = f"--xla_force_host_platform_device_count={devices}"
    return env


def _port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _hyperjax(args, devices=1, **kw) -> subprocess.Popen:
    return subprocess.Popen([sys.executable, "-m", "hyperjax.cli", "run", *args], env=_env(devices),
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, **kw)


def _processes(args, n=2, **kw) -> list[subprocess.Popen]:
    where = ["--coordinator", f"127.0.0.1:{_port()}", "--num-processes", str(n)]
    return [_hyperjax([*args, *where, "--process-id", str(i)], start_new_session=True, **kw) for i in range(n)]


def _finish(procs, timeout=240) -> list[tuple[int, str, str]]:
    """(exit code, stdout, stderr) of each process, once it has ended."""
    outputs = [p.communicate(timeout=timeout) for p in procs]
    return [(p.returncode, *o) for p, o in zip(procs, outputs, strict=True)]


def _params(out):
    return rundir.load(out).restore()[0].params


def _max_difference(a, b) -> float:
    return max(jax.tree.leaves(jax.tree.map(lambda x, y: float(np.max(np.abs(np.asarray(x) - np.asarray(y)))), a, b)))


def test_the_cluster_comes_from_the_arguments_or_a_slurm_or_open_mpi_job():
    c = distributed.cluster("10.0.0.1:1234", 2, 1, environ={})
    assert (c.coordinator, c.num_processes, c.process_id) == ("10.0.0.1:1234", 2, 1)
    assert distributed.cluster(None, None, None, environ={}) is None
    assert distributed.cluster(None, None, None, environ={"SLURM_JOB_ID": "7", "SLURM_NTASKS": "1"}) is None
    assert distributed.cluster(None, None, None, environ={"SLURM_JOB_ID": "7", "SLURM_NTASKS": "4"}).detected == "SLURM"
    assert distributed.cluster(None, None, None, environ={"OMPI_COMM_WORLD_SIZE": "2"}).detected == "Open MPI"
    for args in (("host", 2, 0), ("host:99999", 2, 0), ("host:1", 2, 2), ("host:1", None, 0)):
        with pytest.raises(distributed.DistributedError):
            distributed.cluster(*args, environ={})


def test_two_processes_train_the_parameters_of_two_devices_with_process_0_the_only_writer(tmp_path):
    """2 processes x 1 device and 1 process x 2 devices: the same member at the same batch and seed (1 device:
    the slow test below). One member: its envs are split over the processes, so its gradients and statistics
    reduce across them."""
    runs = {name: tmp_path / name for name in ("two_processes", "two_devices")}
    frames = ["--frames", str(4 * 4 * 8 * 60), "--seeds", "1"]
    procs = _processes([*RUN, *frames, "--out", str(runs["two_processes"])])
    results = _finish(procs)
    assert [code for code, _, _ in results] == [0, 0], results
    assert "over 1 seed(s)" in results[0][1] and "grid_rl2: return" not in results[1][1]  # process 0 reports
    (code, _, err), = _finish([_hyperjax([*RUN, *frames, "--out", str(runs["two_devices"])], devices=2)])
    assert code == 0, err
    config = json.loads((runs["two_processes"] / "config.json").read_text())
    summary = json.loads((runs["two_processes"] / "summary.json").read_text())
    assert config["processes"] == 2 and summary["processes"] == 2 and summary["devices"] == 2
    assert len((runs["two_processes"] / "metrics.csv").read_text().splitlines()) == 1 + 4  # one writer, 4 chunks
    params = {name: _params(out) for name, out in runs.items()}
    assert _max_difference(params["two_processes"], params["two_devices"]) == 0.0  # the same program


def test_a_process_that_never_joins_is_reported_and_nothing_is_written(tmp_path):
    port = _port()
    p = _hyperjax([*RUN, "--frames", "1920", "--out", str(tmp_path / "run"), "--coordinator", f"127.0.0.1:{port}",
                   "--num-processes", "2", "--process-id", "0", "--join-timeout", "5"])
    _, err = p.communicate(timeout=120)
    assert p.returncode == distributed.EXIT_LOST
    lines = [line for line in err.splitlines() if line.startswith("hyperjax:") and "joined process" not in line]
    assert len(lines) == 1 and "not every one of 2 processes" in lines[0] and "within 5 s" in lines[0], err
    assert not (tmp_path / "run").exists()


@pytest.mark.slow
def test_a_killed_process_is_reported_and_the_run_resumes_on_as_many_processes(tmp_path):
    """Kill process 1 mid-run: process 0 stops within seconds naming it (exit 4), the newest checkpoint is
    intact, one process may not resume the run, two finish it with the parameters of an uninterrupted run on
    2 devices, and those are one device's up to float reduction order."""
    out, frames = tmp_path / "run", ["--frames", str(12 * 4 * 8 * 60)]
    procs = _processes([*RUN, *frames, "--out", str(out)])
    deadline = time.monotonic() + 180
    while time.monotonic() < deadline and len((out / "metrics.csv").read_text().splitlines()
                                               if (out / "metrics.csv").exists() else []) < 1 + 3:
        time.sleep(0.2)
    os.killpg(procs[1].pid, signal.SIGKILL)
    killed = time.monotonic()
    code, _, err = _finish(procs[:1], timeout=120)[0]
    assert time.monotonic() - killed < 60 and code == distributed.EXIT_LOST, err
    assert "lost process(es) 1 during chunk" in err, err
    step, damaged = rundir.load(out).intact_step()
    assert step >= 2 and damaged == []  # chunks 0-2 were logged, so checkpoints 1-2 were committed
    alone = _hyperjax(["grid_rl2", "--out", str(out), "--resume"])
    _, err = alone.communicate(timeout=120)
    assert alone.returncode == 2 and "trained by 2 process(es); resume it with 2, not 1" in err
    results = _finish(_processes(["grid_rl2", "--quiet", "--out", str(out), "--resume"]))
    assert [c for c, _, _ in results] == [0, 0], results
    whole = _hyperjax([*RUN, *frames, "--out", str(tmp_path / "whole")], devices=2)
    one = _hyperjax([*RUN, *frames, "--out", str(tmp_path / "one_device")])
    assert [c for c, _, _ in _finish([whole, one])] == [0, 0]
    assert _max_difference(_params(out), _params(tmp_path / "whole")) == 0.0
    assert _max_difference(_params(out), _params(tmp_path / "one_device")) < 1e-5
