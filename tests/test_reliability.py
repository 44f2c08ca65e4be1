"""Never lose a run (issue 35): refusals leave a run directory exactly as it was, one run per directory at a
time, verified checkpoints with fallback, SIGTERM as SIGINT, resume checks its logs, one-line errors with the
CLI's exit codes (2 refused, 3 training failed, 130 interrupted)."""

import errno
import hashlib
import json
import os
import shutil
import signal
import socket
import struct
import subprocess
import sys
import time
from pathlib import Path
from types import SimpleNamespace

import jax
import numpy as np
import pytest

from hyperjax import parallel, rundir
from hyperjax.checkpoint import MANIFEST, Checkpointer
from hyperjax.cli import main
from hyperjax.config import Config, ConfigError, apply_overrides
from hyperjax.runner import RunError, RunInterrupted, TrainingFailed, run
from hyperjax.train import Trainer

TINY = Config(env="grid_world", frames=6 * 8 * 60, num_envs=8, num_steps=60, gru_size=8, base_size="XS",
              num_minibatches=2, updates_per_chunk=1, checkpoint_every=1, checkpoint_min_seconds=0,
              description="tiny")
CLI_TINY = ["--quiet", "--set", "num_envs=8", "num_steps=60", "updates_per_chunk=1", "gru_size=8", "base_size=XS",
            "num_minibatches=2"]


def snapshot(folder: Path) -> dict[str, str]:
    """{relative path: sha256} of every file under `folder`: equal snapshots mean nothing was touched."""
    return {str(f.relative_to(folder)): hashlib.sha256(f.read_bytes()).hexdigest()
            for f in sorted(Path(folder).rglob("*")) if f.is_file()}


@pytest.fixture(scope="module")
def finished(tmp_path_factory) -> Path:
    """A finished 6-chunk run of TINY with checkpoints 4, 5 and 6 (never modified: tests copy it)."""
    out = tmp_path_factory.mktemp("finished") / "run"
    run("tiny", TINY, 1, out, progress=False)
    return out


@pytest.fixture
def copy(finished, tmp_path) -> Path:
    dest = tmp_path / "run"
    shutil.copytree(finished, dest)
    return dest


def cli(args, capsys) -> tuple[int, str]:
    code = main(args)
    err = capsys.readouterr().err.strip()
    return code, err


# --- 1. an existing run is never deleted or overwritten implicitly ---------------------------------------


def test_a_new_run_over_a_finished_one_refuses_and_touches_nothing(copy):
    before = snapshot(copy)
    with pytest.raises(RunError, match=r"already holds a run of 'tiny'.*--resume.*--overwrite"):
        run("tiny", TINY, 1, copy, progress=False)
    assert snapshot(copy) == before and not (copy / rundir.LOCK).exists()


def test_an_invalid_setting_over_a_run_exits_2_and_touches_nothing(copy, capsys):
    before = snapshot(copy)
    code, err = cli(["run", "grid_rl2", "--out", str(copy), "--overwrite", *CLI_TINY, "env=no_such_env"], capsys)
    assert code == 2 and len(err.splitlines()) == 1 and "no_such_env" in err, err
    assert snapshot(copy) == before


def test_ctrl_c_during_compile_of_an_overwrite_leaves_the_old_run(copy, monkeypatch):
    def interrupted_compile(*args, **kwargs):
        raise KeyboardInterrupt

    monkeypatch.setattr(parallel, "sharded_chunk", interrupted_compile)
    before = snapshot(copy)
    with pytest.raises(RunInterrupted, match="before training started"):
        run("tiny", TINY, 1, copy, overwrite=True, progress=False)
    assert snapshot(copy) == before
    assert [p.name for p in copy.parent.iterdir()] == ["run"]  # nothing archived either


def test_overwrite_moves_the_old_run_to_a_sibling_then_trains(copy):
    before = snapshot(copy)
    notes = []
    summary = run("tiny", TINY.replace(frames=8 * 60), 1, copy, overwrite=True, progress=False, log_fn=notes.append)
    (archived,) = [p for p in copy.parent.iterdir() if p.name.startswith("run.replaced-")]
    assert snapshot(archived) == before
    assert any(str(archived) in n for n in notes)
    assert summary["frames"] == 8 * 60 and len((copy / "metrics.csv").read_text().splitlines()) == 2


# --- 2. one run per directory ----------------------------------------------------------------------------


def test_a_stale_lock_is_taken_over_and_a_live_one_refuses(tmp_path):
    out = tmp_path / "r"
    out.mkdir()
    dead = subprocess.Popen([sys.executable, "-c", "pass"])
    dead.wait()
    (out / rundir.LOCK).write_text(json.dumps({"pid": dead.pid, "host": socket.gethostname()}))
    with rundir.Lock(out):
        assert json.loads((out / rundir.LOCK).read_text())["pid"] == os.getpid()
        with pytest.raises(rundir.RunDirError, match=f"in use by another run \\(pid {os.getpid()} on"):
            rundir.Lock(out).__enter__()
    assert not (out / rundir.LOCK).exists()
    (out / rundir.LOCK).write_text(json.dumps({"pid": 1, "host": "elsewhere"}))  # can't tell: refuse
    with pytest.raises(rundir.RunDirError, match="pid 1 on elsewhere"):
        rundir.Lock(out).__enter__()


def wait_for_rows(out: Path, rows: int, proc, timeout: float = 240) -> None:
    deadline = time.time() + timeout
    while time.time() < deadline and proc.poll() is None:
        if (out / "metrics.csv").exists() and len((out / "metrics.csv").read_text().splitlines()) > rows:
            return
        time.sleep(0.2)
    raise AssertionError(f"no {rows} rows in time: {proc.poll()}")


def test_a_second_run_refuses_while_the_first_trains_and_sigterm_checkpoints(tmp_path):
    """Items 2 and 4, with real processes: the second run (even with --overwrite) refuses and touches nothing;
    SIGTERM stops the first after its chunk in flight with a checkpoint although none was due, exit 130."""
    out = tmp_path / "run"
    cmd = [sys.executable, "-m", "hyperjax.cli", "run", "grid_rl2", "--out", str(out), "--frames", "1e9",
           *CLI_TINY, "checkpoint_every=1000", "checkpoint_min_seconds=3600"]
    env = dict(os.environ, JAX_PLATFORMS="cpu")
    first = subprocess.Popen(cmd, stderr=subprocess.PIPE, text=True, env=env)
    try:
        wait_for_rows(out, 2, first)
        seconds = [subprocess.Popen([*cmd, *extra], stderr=subprocess.PIPE, text=True, env=env)
                   for extra in ([], ["--overwrite"])]
        for second in seconds:
            err = second.communicate(timeout=180)[1]
            assert second.returncode == 2, err
            assert err.count("\n") == 1 and f"in use by another run (pid {first.pid}" in err, err
        assert first.poll() is None
        first.send_signal(signal.SIGTERM)
        _, err = first.communicate(timeout=120)
    finally:
        first.kill()
    assert first.returncode == 130, err
    assert "SIGTERM: stopped after chunk" in err and "--resume" in err
    rows = len((out / "metrics.csv").read_text().splitlines()) - 1
    ck = Checkpointer(out / "checkpoints")
    assert ck.steps() == [rows] and ck.verify(rows) is None  # the stop's checkpoint, the only one
    ck.close()
    assert not (out / rundir.LOCK).exists() and not list(tmp_path.glob("run.replaced-*"))


# --- 3. checkpoints are verified; a damaged one falls back to the newest intact one ----------------------


def largest_file(step_folder: Path) -> Path:
    files = [f for f in step_folder.rglob("*") if f.is_file() and f.name != MANIFEST]
    return max(files, key=lambda f: f.stat().st_size)


def garble(f: Path, n: int = 64) -> None:
    data = bytearray(f.read_bytes())
    at = len(data) // 2
    data[at:at + n] = bytes((b + 1) % 256 for b in data[at:at + n])
    f.write_bytes(bytes(data))


def test_garbled_and_truncated_checkpoints_fall_back_to_the_newest_intact_one(copy, finished):
    garble(largest_file(copy / "checkpoints" / "6"))
    rd = rundir.load(copy, "tiny")
    state, chunk = rd.restore()
    assert chunk == 5 and "checkpoint 6" in rd.notes[0] and "fails its checksum" in rd.notes[0]
    intact, _ = rundir.load(finished).restore(step=5)
    for x, y in zip(jax.tree.leaves(state), jax.tree.leaves(intact), strict=True):
        np.testing.assert_array_equal(np.asarray(x), np.asarray(y))
    f = largest_file(copy / "checkpoints" / "5")
    f.write_bytes(f.read_bytes()[: f.stat().st_size // 2])
    assert rundir.load(copy).intact_step() == (4, [6, 5])
    ck = Checkpointer(copy / "checkpoints")
    assert "truncated" in ck.verify(5) and ck.verify(4) is None
    ck.close()


def test_a_checkpoint_without_checksums_is_used_and_named_unverified(copy):
    (copy / "checkpoints" / "6" / MANIFEST).unlink()  # as an older hyperjax, or a kill right after orbax's commit
    rd = rundir.load(copy)
    assert rd.intact_step() == (6, []) and "restoring it unverified" in rd.notes[0]


def test_no_intact_checkpoint_refuses_and_touches_nothing(copy):
    for step in (4, 5, 6):
        garble(largest_file(copy / "checkpoints" / str(step)))
    before = snapshot(copy)
    with pytest.raises(RunError, match="no intact checkpoint in .*checkpoint 6: .* fails its checksum; 2 older"):
        run("tiny", TINY, 1, copy, resume=True, progress=False)
    assert snapshot(copy) == before


def test_resume_past_a_damaged_checkpoint_repeats_the_run_and_tensorboard_has_no_duplicate(copy, finished):
    """Items 3 and 10 (TensorBoard): resuming from checkpoint 5 past a garbled 6 sets 6 aside and retrains
    chunk 5 to the same final state; TensorBoard's purge drops the chunk's first point."""
    garble(largest_file(copy / "checkpoints" / "6"))
    notes = []
    summary = run("tiny", TINY, 1, copy, resume=True, progress=False, log_fn=notes.append)
    assert summary["resumed_from_chunk"] == 5
    assert (copy / rundir.CORRUPTED / "6").is_dir() and any("damaged" in n for n in notes)
    final, chunk = rundir.load(copy).restore()
    expected, _ = rundir.load(finished).restore()
    assert chunk == 6
    for x, y in zip(jax.tree.leaves(final), jax.tree.leaves(expected), strict=True):
        np.testing.assert_array_equal(np.asarray(x), np.asarray(y))
    steps = tensorboard_steps(copy / "tensorboard", "return/seed_0")
    assert steps == sorted(set(steps)) and len(steps) == 6


def tensorboard_steps(folder: Path, tag: str) -> list[int]:
    """The steps of `tag` as TensorBoard shows them: reading the event files in order, a SessionLog START at
    step s (a writer's purge_step) drops the points at steps >= s read before it."""
    from tensorboardX.proto import event_pb2

    steps = []
    for path in sorted(folder.glob("events.*")):
        data = path.read_bytes()
        i = 0
        while i < len(data):
            (n,) = struct.unpack("<Q", data[i:i + 8])
            event = event_pb2.Event.FromString(data[i + 12:i + 12 + n])
            i += 12 + n + 4
            if event.HasField("session_log") and event.session_log.status == event.session_log.START:
                steps = [s for s in steps if s < event.step]
            for v in event.summary.value:
                if v.tag == tag:
                    steps.append(event.step)
    return steps


def test_a_config_that_does_not_fit_the_checkpoint_says_so_not_corrupted(copy):
    saved = json.loads((copy / "config.json").read_text())
    (copy / "config.json").write_text(json.dumps({**saved, "gru_size": 16}))
    with pytest.raises(rundir.RunDirError, match="shape mismatch, not damage") as e:
        rundir.load(copy).restore()
    assert "corrupt" not in str(e.value)


# --- 5. resume checks metrics.csv ------------------------------------------------------------------------


@pytest.mark.parametrize("damage", ["shortened", "missing", "garbage"])
def test_resume_refuses_a_metrics_file_without_every_chunk_and_touches_nothing(copy, damage):
    path = copy / "metrics.csv"
    if damage == "shortened":
        path.write_text("\n".join(path.read_text().splitlines()[:4]) + "\n")  # chunks 0..2 of 6
    elif damage == "missing":
        path.unlink()
    else:
        path.write_bytes(b"\x00\xff garbage\n1,2\n")
    before = snapshot(copy)
    with pytest.raises(RunError, match="metrics.csv"):
        run("tiny", TINY, 1, copy, resume=True, progress=False)
    assert snapshot(copy) == before


def test_resume_refuses_a_garbage_diverged_file(copy):
    (copy / "diverged.json").write_text("{not json")
    before = snapshot(copy)
    with pytest.raises(RunError, match="diverged.json is unreadable"):
        run("tiny", TINY, 1, copy, resume=True, progress=False)
    assert snapshot(copy) == before


def test_resume_without_a_checkpoint_says_so_before_compiling(tmp_path, monkeypatch):
    def no_compile(*args, **kwargs):
        raise AssertionError("compiled before checking for a checkpoint")

    monkeypatch.setattr(parallel, "sharded_chunk", no_compile)
    out = tmp_path / "r"
    out.mkdir()
    rundir.write_config(out, "tiny", rundir.Members(1, (TINY.lr,)), TINY)
    with pytest.raises(RunError, match="no checkpoint to resume"):
        run("tiny", TINY, 1, out, resume=True, progress=False)


# --- 6, 8, 9, 10: bad input: one line, exit 2, nothing written --------------------------------------------


@pytest.mark.parametrize("args, message", [
    (["--lrs", "1e-3,1e-3"], "learning rate 0.001 given twice"),
    (["--lrs", "1e-3,nan"], "positive and finite"),
    (["--lrs", "inf"], "positive and finite"),
    (["--frames", "inf"], "argument --frames: must be a positive integer"),
    (["--seeds", "inf"], "argument --seeds: must be a positive integer"),
    (["--frames", "1e30"], "argument --frames: must be at most"),
    (["--resume", "--overwrite"], "not allowed with argument"),
])
def test_bad_numbers_exit_2_with_one_line(args, message, tmp_path, capsys):
    with pytest.raises(SystemExit) as exc:
        main(["run", "grid_rl2", "--out", str(tmp_path / "r"), *args])
    err = capsys.readouterr().err.strip()
    assert exc.value.code == 2 and len(err.splitlines()) == 1 and message in err, err
    assert not (tmp_path / "r").exists()


def test_frames_beyond_the_update_counter_are_refused_before_compiling(tmp_path, capsys):
    code, err = cli(["run", "grid_rl2", "--out", str(tmp_path / "r"), "--set", "frames=1e13"], capsys)
    assert code == 2 and len(err.splitlines()) == 1 and "more than a run can count" in err, err
    code, err = cli(["run", "grid_rl2", "--out", str(tmp_path / "r"), "--set", "frames=1e30"], capsys)
    assert code == 2 and len(err.splitlines()) == 1 and "frames" in err and "at most" in err, err  # its range
    assert not (tmp_path / "r").exists()


def test_duplicate_learning_rates_are_refused_by_run_too(tmp_path):
    with pytest.raises(RunError, match="repeat a value"):
        run("tiny", TINY, 1, tmp_path / "r", lrs=[1e-3, 0.001], progress=False)
    assert not (tmp_path / "r").exists()


def test_more_seeds_than_memory_refuses_with_the_estimate(tmp_path, capsys):
    code, err = cli(["run", "grid_rl2", "--out", str(tmp_path / "r"), "--seeds", "1000000", "--frames", "1920",
                     "--set", "num_envs=16", "num_steps=60"], capsys)
    assert code == 2 and len(err.splitlines()) == 1 and "1,000,000 members need about" in err, err
    assert "GiB of 1 cpu device(s)" in err and not (tmp_path / "r").exists()


def test_checkpoints_kept_fit_the_disk_and_a_disk_without_room_for_two_refuses(tmp_path, monkeypatch):
    """Keeping k checkpoints takes room for k + 1 (the newest is written before the oldest goes); the ones already
    in the run count as room. A run on a disk with room for 3 keeps 2, and one without room for 2 never starts."""
    from hyperjax import runner

    free = {"bytes": 0}
    monkeypatch.setattr(runner.shutil, "disk_usage", lambda path: SimpleNamespace(free=free["bytes"]))
    out = tmp_path / "r"
    for room, keep in [(100, 3), (4, 3), (3.9, 2), (2, 1)]:
        free["bytes"] = int(room * 1000)
        assert runner.checkpoints_to_keep(out, 1000) == keep, room
    (out / rundir.CHECKPOINTS / "7").mkdir(parents=True)
    (out / rundir.CHECKPOINTS / "7" / "data").write_bytes(b"x" * 1000)
    free["bytes"] = 1000
    assert runner.checkpoints_to_keep(out, 1000) == 1  # the held checkpoint's room and the free room: 2
    free["bytes"] = 999
    with pytest.raises(RunError, match="two must fit"):
        runner.checkpoints_to_keep(out, 1000)

    state = runner.memory_estimate(runner.make_train(TINY), rundir.Members(1, (TINY.lr,))).checkpoint
    free["bytes"] = 3 * state
    notes = []
    run("tiny", TINY, 1, tmp_path / "run", progress=False, log_fn=notes.append)  # 6 chunks, a save after each
    steps = sorted(int(p.name) for p in (tmp_path / "run" / rundir.CHECKPOINTS).iterdir() if p.name.isdigit())
    assert steps == [5, 6] and any("keeping the newest 2 checkpoint(s)" in n for n in notes), (steps, notes)
    free["bytes"] = state
    with pytest.raises(RunError, match="two must fit"):
        run("tiny", TINY, 1, tmp_path / "never", progress=False)
    assert not (tmp_path / "never").exists()


def test_a_path_component_too_long_or_unwritable_out_exits_2(tmp_path, capsys, monkeypatch):
    code, err = cli(["run", "grid_rl2", "--out", str(tmp_path / ("x" * 300)), "--frames", "480", *CLI_TINY], capsys)
    assert code == 2 and len(err.splitlines()) == 1 and "cannot write to" in err and "name too long" in err, err
    readonly = tmp_path / "readonly"
    readonly.mkdir()
    real_open = os.open

    def refuse_inside(path, *args, **kwargs):  # as a read-only mount does (root ignores chmod)
        if str(path).startswith(str(readonly)):
            raise PermissionError(errno.EACCES, os.strerror(errno.EACCES), str(path))
        return real_open(path, *args, **kwargs)

    monkeypatch.setattr(os, "open", refuse_inside)
    code, err = cli(["run", "grid_rl2", "--out", str(readonly / "r"), "--frames", "480", *CLI_TINY], capsys)
    assert code == 2 and len(err.splitlines()) == 1 and "Permission denied" in err, err
    assert list(readonly.iterdir()) == []


def test_a_full_disk_during_a_checkpoint_is_one_line_and_the_earlier_checkpoints_stay(tmp_path, monkeypatch):
    import orbax.checkpoint as ocp

    original, calls = ocp.CheckpointManager.save, []

    def disk_full_on_the_third(self, step, *args, **kwargs):
        calls.append(step)
        if len(calls) == 3:
            raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))
        return original(self, step, *args, **kwargs)

    monkeypatch.setattr(ocp.CheckpointManager, "save", disk_full_on_the_third)
    out = tmp_path / "r"
    with pytest.raises(RunError, match=r"saving checkpoint 3 .* No space left on device.*--resume$") as e:
        run("tiny", TINY, 1, out, progress=False)
    assert "\n" not in str(e.value)
    ck = Checkpointer(out / "checkpoints")
    assert ck.steps() == [1, 2] and ck.verify(2) is None
    ck.close()
    assert not (out / rundir.LOCK).exists()


def test_report_out_at_a_file_exits_2(tmp_path, capsys):
    (tmp_path / "runs").mkdir()
    (tmp_path / "file").write_text("x")
    code, err = cli(["report", str(tmp_path / "runs"), "--out", str(tmp_path / "file")], capsys)
    assert code == 2 and len(err.splitlines()) == 1 and "is a file" in err
    assert (tmp_path / "file").read_text() == "x"


@pytest.mark.parametrize("override", ["episodes_per_trial=-1", "clip_eps=-1", "entropy_coef=nan",
                                      "checkpoint_min_seconds=nan", "lr=inf"])
def test_out_of_range_config_values_are_refused(override):
    with pytest.raises(ConfigError):
        apply_overrides(Config(), [override])


def test_a_misspelt_experiment_gets_a_suggestion(tmp_path, capsys):
    code, err = cli(["run", "grid_rl", "--out", str(tmp_path / "r")], capsys)
    assert code == 2 and "did you mean grid_rl2" in err and len(err.splitlines()) == 1


def test_set_before_the_experiment_keeps_its_name(tmp_path, capsys):
    code, err = cli(["run", "--out", str(tmp_path / "r"), "--set", "num_envs=2.5", "grid_rl2"], capsys)
    assert code == 2 and "invalid value for num_envs: '2.5' is not an integer" in err, err


def test_version(capsys):
    import hyperjax

    with pytest.raises(SystemExit) as exc:
        main(["--version"])
    assert exc.value.code == 0 and capsys.readouterr().out.strip() == f"hyperjax {hyperjax.__version__}"


def test_every_member_diverged_exits_3_not_2(tmp_path, monkeypatch, capsys):
    import jax.numpy as jnp

    original = Trainer.run_chunk

    def poisoned(self, state, chunk=0):
        state, metrics = original(self, state, chunk)
        return state, dict(metrics, value_loss=jnp.float32(jnp.nan))

    monkeypatch.setattr(Trainer, "run_chunk", poisoned)
    code, err = cli(["run", "grid_rl2", "--out", str(tmp_path / "r"), "--frames", "960", *CLI_TINY], capsys)
    assert code == 3 and "every member has diverged" in err and len(err.splitlines()) == 1, err
    assert json.loads((tmp_path / "r" / "summary.json").read_text())["diverged"] == {"seed_0": 0}
    assert issubclass(TrainingFailed, RunError)  # callers that catch RunError still see it
