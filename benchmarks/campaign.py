"""Run a plan of trainings across the GPU machine's 10-minute calls, continuing cut runs from /tmp.

    python benchmarks/campaign.py PLAN [--out DIR] [--deadline-seconds S] [--parallel N]
                                       [--dry-run [--device-gib G] [--disk-gib G]]
    python benchmarks/campaign.py collect TAR [--results DIR]

A plan (`benchmarks/plans/*.json`) is a JSON object: `results` (the folder its finished runs are collected
into, relative to the checkout), `entries` (in priority order), and optionally `set` (overrides put before
every entry's own) and `notes` (free text). An entry is
`{"name", "experiment", "frames", "seeds", "set": ["key=value", ...], "lrs": [lr, ...], "inits": [scheme, ...],
"alone": true}`, `set`, `lrs`, `inits` and `alone` optional; `name` names its run folder.

One call trains the plan's unfinished entries in order, each as a subprocess
`python -m hyperjax.cli run EXPERIMENT --out STATE/NAME ...` (`--resume` when STATE/NAME holds a checkpoint),
where STATE is `/tmp/hyperjax_campaign/<plan file stem>` (kept while the machine stays warm). With `--parallel N`,
N runs share the GPU (a program of few members leaves most of it idle), each limited to 90% / N of its memory, and
the next entry starts as one ends. An entry with `"alone": true` runs with no other beside it, on all of the GPU's
memory: it starts once the runs before it have ended, and the entries after it start once it ends (a program that
fills the GPU by itself trains faster alone than sharing it by time slices). An entry is
finished when `<results>/<name>/summary.json` (in the checkout) or `STATE/<name>/summary.json` exists; it is
skipped as failed when the campaign log of either place records it failed (exit 2: refused, 3: every member
diverged, any other non-zero code: a crash) or when it was twice killed in a call in which it finished no
chunk although it had started with `STUCK_SECONDS` or more before the deadline (a run started late and killed
while compiling is not counted).

Before the deadline (`--deadline-seconds` after `--since`, default: the start of this process) a run is sent
SIGINT, on which the CLI finishes the chunk in flight, saves a checkpoint and exits 130. It is sent as soon as
the chunk after the one in flight would not end, checkpoint saved, before the deadline: a chunk's duration is
the longest of the last three `train_seconds` steps of its metrics.csv, the save is allowed `--save-seconds`.
No entry is started or resumed with less than `--min-start-seconds` left (compilation comes first). A run
still alive `--grace-seconds` after the deadline (compiling, or saving) is killed; it resumes from its last
checkpoint, if any, in the next call.

At the end the call writes `OUT/campaign.tar.gz` (OUT: `--out`, else `$OUT`): `campaign/manifest.json`
(the plan, its results folder, and each run's status and frames), `campaign/campaign_log.jsonl` (this
machine's events: started, resumed, interrupted, killed, finished, failed, each with frames and exit code),
and `campaign/runs/<name>/` with summary.json, metrics.csv, config.json, curve.png, run.log (and
diverged.json) of each finished or failed run and metrics.csv, config.json, run.log of each unfinished one.
Checkpoints stay in STATE.

`collect TAR` writes the finished and failed runs of a returned tar into the plan's results folder (never over
a different finished run there: that run is refused, and the exit code is 1) and appends the log lines it does
not yet hold to `<results>/campaign_log.jsonl`. Unfinished runs are listed, not written.

`--dry-run` checks every entry against the experiment registry, prints its device memory estimate and checkpoint
size (as `hyperjax run` reckons them; naming an entry that would not fit `--device-gib` of device memory, or its
share under `--parallel`, or two of whose checkpoints would not fit `--disk-gib` of disk, and with `--parallel N`
each N consecutive entries whose checkpoints would not fit the disk together) and the commands the next call
would run.

Exit codes: 0 done, 1 some run refused by `collect`, 2 a bad plan, tar or argument (one line on stderr).
"""

from __future__ import annotations

import argparse
import csv
import io
import json
import math
import os
import re
import shutil
import signal
import subprocess
import sys
import tarfile
import threading
import time
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass
from datetime import UTC, datetime
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
STATE_ROOT = Path("/tmp/hyperjax_campaign")
KEEP_FINISHED = ("summary.json", "metrics.csv", "config.json", "curve.png", "run.log", "diverged.json")
KEEP_UNFINISHED = ("metrics.csv", "config.json", "run.log", "diverged.json")
LOG = "campaign_log.jsonl"
TAR = "campaign.tar.gz"
TAR_LIMIT = 16 * 2**20
EXIT_INTERRUPTED = 130
STUCK_SECONDS = 300.0  # a run given this long before the deadline that twice logs no chunk is failed
NAME = re.compile(r"^[A-Za-z0-9][A-Za-z0-9_.-]*$")


def memory_fraction(parallel: int) -> float:
    """The share of the GPU's memory each of `parallel` runs side by side may take (1 for one run alone)."""
    return 0.9 / parallel if parallel > 1 else 1.0


class UsageError(ValueError):
    """A bad plan, tar or argument: one line for the user, exit 2."""


@dataclass(frozen=True)
class Entry:
    name: str
    experiment: str
    frames: int
    seeds: int
    set: tuple[str, ...] = ()
    lrs: tuple[float, ...] = ()
    inits: tuple[str, ...] = ()
    alone: bool = False

    def cli_args(self, run_dir: Path, resume: bool) -> list[str]:
        """Arguments of `hyperjax run` for this entry (a resume takes everything from the run's config.json)."""
        args = ["run", self.experiment, "--out", str(run_dir), "--quiet"]
        if resume:
            return args + ["--resume"]
        args += ["--frames", str(self.frames), "--seeds", str(self.seeds)]
        if self.lrs:
            args += ["--lrs", ",".join(f"{lr:g}" for lr in self.lrs)]
        if self.inits:
            args += ["--inits", ",".join(self.inits)]
        if self.set:
            args += ["--set", *self.set]
        return args


@dataclass(frozen=True)
class Plan:
    path: Path
    results: Path
    entries: tuple[Entry, ...]
    state: Path  # this machine's run dirs, logs and campaign log: STATE_ROOT/<plan stem> unless given


def _positive_int(value, what: str) -> int:
    if isinstance(value, bool) or not isinstance(value, int | float) or not math.isfinite(value) \
            or value != int(value) or value <= 0:
        raise UsageError(f"{what} must be a positive integer, got {value!r}")
    return int(value)


def _names(value, what: str) -> tuple[str, ...]:
    if not isinstance(value, list) or not all(isinstance(x, str) and NAME.match(x) for x in value):
        raise UsageError(f"{what} must be a list of names")
    return tuple(value)


def _strings(value, what: str) -> tuple[str, ...]:
    if not isinstance(value, list) or not all(isinstance(x, str) for x in value):
        raise UsageError(f"{what} must be a list of strings")
    bad = [x for x in value if "=" not in x]
    if bad:
        raise UsageError(f"{what}: {bad[0]!r} is not KEY=VALUE")
    return tuple(value)


def load_plan(path: Path, state: Path | None = None) -> Plan:
    """Parse and check a plan file; raises UsageError with a one-line message."""
    try:
        data = json.loads(Path(path).read_text())
    except FileNotFoundError:
        raise UsageError(f"no plan file {path}") from None
    except (OSError, UnicodeDecodeError) as e:
        raise UsageError(f"cannot read plan {path}: {e}") from None
    except json.JSONDecodeError as e:
        raise UsageError(f"plan {path} is not valid JSON: {e}") from None
    if not isinstance(data, dict):
        raise UsageError(f"plan {path} must be a JSON object with 'results' and 'entries'")
    unknown = set(data) - {"results", "entries", "set", "notes"}
    if unknown:
        raise UsageError(f"plan {path}: unknown key {sorted(unknown)[0]!r} (valid: results, entries, set, notes)")
    if not isinstance(data.get("results"), str) or not data["results"]:
        raise UsageError(f"plan {path}: 'results' must name the results folder, e.g. \"results/table1\"")
    common = _strings(data.get("set", []), f"plan {path}: 'set'")
    raw = data.get("entries")
    if not isinstance(raw, list) or not raw:
        raise UsageError(f"plan {path}: 'entries' must be a non-empty list")
    entries, seen = [], set()
    for i, e in enumerate(raw):
        where = f"plan {path}, entry {i}"
        if not isinstance(e, dict):
            raise UsageError(f"{where}: must be an object")
        unknown = set(e) - {"name", "experiment", "frames", "seeds", "set", "lrs", "inits", "alone"}
        if unknown:
            raise UsageError(f"{where}: unknown key {sorted(unknown)[0]!r} "
                             f"(valid: name, experiment, frames, seeds, set, lrs, inits, alone)")
        missing = [k for k in ("name", "experiment", "frames", "seeds") if k not in e]
        if missing:
            raise UsageError(f"{where}: missing {missing[0]!r}")
        name = e["name"]
        if not isinstance(name, str) or not NAME.match(name):
            raise UsageError(f"{where}: name {name!r} must be letters, digits, '_', '.' or '-'")
        if name in seen:
            raise UsageError(f"{where}: name {name!r} is used twice")
        seen.add(name)
        if not isinstance(e["experiment"], str) or not e["experiment"]:
            raise UsageError(f"{where} ({name}): 'experiment' must be a name")
        lrs = e.get("lrs", [])
        if not isinstance(lrs, list) or not all(isinstance(x, int | float) and not isinstance(x, bool) and x > 0
                                                for x in lrs):
            raise UsageError(f"{where} ({name}): 'lrs' must be a list of positive numbers")
        if not isinstance(e.get("alone", False), bool):
            raise UsageError(f"{where} ({name}): 'alone' must be true or false")
        entries.append(Entry(name=name, experiment=e["experiment"],
                             frames=_positive_int(e["frames"], f"{where} ({name}): 'frames'"),
                             seeds=_positive_int(e["seeds"], f"{where} ({name}): 'seeds'"),
                             set=common + _strings(e.get("set", []), f"{where} ({name}): 'set'"),
                             lrs=tuple(float(x) for x in lrs),
                             inits=_names(e.get("inits", []), f"{where} ({name}): 'inits'"),
                             alone=e.get("alone", False)))
    results = Path(data["results"])
    return Plan(path=Path(path), results=results if results.is_absolute() else ROOT / results,
                entries=tuple(entries), state=Path(state).resolve() if state else STATE_ROOT / Path(path).stem)


# ---------------------------------------------------------------------------------------------- run state

def read_log(path: Path) -> list[dict]:
    if not path.exists():
        return []
    events = []
    for line in path.read_text().splitlines():
        try:
            events.append(json.loads(line))
        except json.JSONDecodeError:
            continue  # a line cut by a kill: the others still count
    return events


def metrics_rows(run_dir: Path) -> list[dict]:
    try:
        with open(run_dir / "metrics.csv", newline="") as f:
            return [r for r in csv.DictReader(f) if r.get("train_seconds")]
    except (FileNotFoundError, csv.Error):
        return []


def frames_done(run_dir: Path) -> int:
    rows = metrics_rows(run_dir)
    return int(rows[-1]["frames"]) if rows else 0


def checkpoint_chunk(run_dir: Path) -> int | None:
    """Chunks done at the run's latest finished checkpoint (orbax: one folder per save, named by that count)."""
    ckpt = run_dir / "checkpoints"
    steps = [int(p.name) for p in ckpt.iterdir() if p.is_dir() and p.name.isdigit()] if ckpt.is_dir() else []
    return max(steps) if steps else None


def has_checkpoint(run_dir: Path) -> bool:
    return checkpoint_chunk(run_dir) is not None


def planned_chunks(run_dir: Path) -> int | None:
    """Chunks the run in `run_dir` trains in all, from its config.json (None before it is written)."""
    from hyperjax.config import ConfigError, from_dict

    try:
        return from_dict(json.loads((run_dir / "config.json").read_text())).num_chunks
    except (OSError, ValueError, KeyError, TypeError, ConfigError):
        return None


def same_run(run_dir: Path, entry: Entry) -> bool:
    """Was the run in `run_dir` started from this entry (experiment, frames, seeds)? A plan edited since
    starts the entry over rather than resume the old settings."""
    try:
        saved = json.loads((run_dir / "config.json").read_text())
    except (OSError, ValueError):
        return False
    return (saved.get("experiment"), saved.get("frames"), saved.get("seeds")) == \
        (entry.experiment, entry.frames, entry.seeds)


def batches(entries: list[Entry]) -> list[list[Entry]]:
    """Entries in order, cut into the groups that may run side by side: each `alone` entry is a group of its own,
    the entries between two of them one group."""
    groups: list[list[Entry]] = []
    for e in entries:
        if e.alone or not groups or groups[-1][0].alone:
            groups.append([e])
        else:
            groups[-1].append(e)
    return groups


def sharing(entry: Entry, parallel: int) -> int:
    """How many runs share the GPU while `entry` runs under `--parallel`: 1 for an `alone` entry."""
    return 1 if entry.alone else parallel


def run_log(plan: Plan, entry: Entry) -> Path:
    """What an entry's runs printed, across calls (beside its run dir: the CLI wants that dir empty or a run)."""
    return plan.state / "logs" / f"{entry.name}.log"


def status(plan: Plan, entry: Entry, events: list[dict]) -> str:
    """'finished', 'failed' or 'todo' for an entry, from the results folder, the state dir and the logs."""
    mine = [e for e in events if e.get("entry") == entry.name]
    if any(e.get("event") == "failed" for e in mine):  # a run whose members all diverged has a summary too
        return "failed"
    if sum(e.get("event") == "killed" and not e.get("chunks_this_call")
           and e.get("had_seconds", STUCK_SECONDS) >= STUCK_SECONDS for e in mine) >= 2:
        return "failed"
    if (plan.results / entry.name / "summary.json").exists() or (plan.state / entry.name / "summary.json").exists():
        return "finished"
    return "todo"


# ---------------------------------------------------------------------------------------------- one call

class Campaign:
    """One call of a plan: run entries until the deadline, then pack."""

    def __init__(self, plan: Plan, *, deadline: float, save_seconds: float, min_start_seconds: float,
                 grace_seconds: float, parallel: int = 1, poll_seconds: float = 0.5):
        self.plan, self.deadline, self.parallel = plan, deadline, parallel
        self.save_seconds, self.min_start_seconds = save_seconds, min_start_seconds
        self.grace_seconds, self.poll_seconds = grace_seconds, poll_seconds
        self.call = datetime.now(UTC).strftime("%Y%m%dT%H%M%SZ")
        plan.state.mkdir(parents=True, exist_ok=True)
        self.log_path = plan.state / LOG
        self.lock = threading.Lock()  # runs of a parallel call log from their own threads

    def events(self) -> list[dict]:
        return read_log(self.plan.results / LOG) + read_log(self.log_path)

    def log(self, entry: Entry, event: str, **fields) -> None:
        record = {"time": datetime.now(UTC).isoformat(timespec="seconds"), "call": self.call,
                  "entry": entry.name, "experiment": entry.experiment, "event": event, **fields}
        with self.lock:
            with open(self.log_path, "a") as f:
                f.write(json.dumps(record) + "\n")
            print(f"campaign: {entry.name}: {event} " + " ".join(f"{k}={v}" for k, v in fields.items()),
                  flush=True)

    def run_all(self) -> None:
        """Run the unfinished entries in plan order, `parallel` at a time (each start waits for a free slot), an
        `alone` entry by itself."""
        todo = [e for e in self.plan.entries if status(self.plan, e, self.events()) == "todo"]
        for batch in batches(todo):
            with ThreadPoolExecutor(max_workers=sharing(batch[0], self.parallel)) as pool:
                for future in [pool.submit(self.start_if_time, e) for e in batch]:
                    future.result()  # a crash of the runner itself (not of a run) surfaces here

    def start_if_time(self, entry: Entry) -> None:
        left = self.deadline - time.time()
        if left < self.min_start_seconds:
            print(f"campaign: {left:.0f} s left, less than --min-start-seconds; {entry.name} waits for the next "
                  f"call", flush=True)
            return
        self.run_one(entry)

    def run_one(self, entry: Entry) -> None:
        run_dir = self.plan.state / entry.name
        resume = has_checkpoint(run_dir) and same_run(run_dir, entry)
        start_frames = frames_done(run_dir) if resume else 0
        args = [sys.executable, "-m", "hyperjax.cli", *entry.cli_args(run_dir, resume)]
        self.log(entry, "resumed" if resume else "started", frames=start_frames, of_frames=entry.frames)
        t0 = time.time()
        log_path = run_log(self.plan, entry)
        log_path.parent.mkdir(parents=True, exist_ok=True)
        with open(log_path, "a" if resume else "w") as out:
            out.write(f"# campaign call {self.call}: {' '.join(args[1:])}\n")
            out.flush()
            proc = subprocess.Popen(args, stdout=out, stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL,
                                    cwd=ROOT, env=self.run_env(entry))
            rc, how = self.watch(proc, run_dir, started=t0, first_chunk=checkpoint_chunk(run_dir) if resume else 0)
        frames = frames_done(run_dir)
        chunks_this_call = sum(int(r["frames"]) > start_frames for r in metrics_rows(run_dir))
        common = dict(frames=frames, of_frames=entry.frames, exit_code=rc, seconds=round(time.time() - t0, 1))
        summary = run_dir / "summary.json"
        if rc == 0 and summary.exists():
            s = json.loads(summary.read_text())
            self.log(entry, "finished", **common, return_mean=s.get("return_mean"), return_se=s.get("return_se"))
        elif how == "killed":
            self.log(entry, "killed", **common, chunks_this_call=chunks_this_call,
                     had_seconds=round(self.deadline - t0, 1),
                     note="still running past the deadline; resumes from its last checkpoint" if has_checkpoint(
                         run_dir) else "still running past the deadline; no checkpoint: starts over")
        elif rc == EXIT_INTERRUPTED and has_checkpoint(run_dir):
            self.log(entry, "interrupted", **common, chunks_this_call=chunks_this_call)
        else:
            note = {2: "refused or stopped (see run.log)", 3: "training failed: every member diverged"}.get(
                rc, "crashed (see run.log)")
            self.log(entry, "failed", **common, note=note)

    def run_env(self, entry: Entry) -> dict[str, str]:
        """A run's environment: with runs side by side on one GPU, each may take 90% / parallel of its memory
        (JAX's default, 75% for the first process, would leave the others none); a fraction set by the caller
        stands."""
        env, n = dict(os.environ), sharing(entry, self.parallel)
        if n > 1:
            env.setdefault("XLA_PYTHON_CLIENT_MEM_FRACTION", f"{memory_fraction(n):.3f}")
        return env

    def watch(self, proc: subprocess.Popen, run_dir: Path, *, started: float, first_chunk: int) -> tuple[int, str]:
        """Wait for the run, sending SIGINT when the next chunk would not fit; (exit code, 'exited'|'killed').

        SIGINT is only sent once the run has logged a chunk of its own (`first_chunk`, the chunk it starts
        from, or later, in a metrics.csv written since `started`): before, it is compiling, outside the loop
        that turns SIGINT into a checkpoint (a resumed run's metrics.csv still holds the earlier calls' rows
        until then)."""
        seen_rows, row_time, interrupted = 0, None, False
        total = None
        while True:
            try:
                return proc.wait(timeout=self.poll_seconds), "exited"
            except subprocess.TimeoutExpired:
                pass
            now = time.time()
            if now > self.deadline + self.grace_seconds:
                proc.kill()
                proc.wait()
                return proc.returncode, "killed"
            if interrupted:
                continue
            rows = metrics_rows(run_dir)
            try:
                fresh = (run_dir / "metrics.csv").stat().st_mtime >= started
            except FileNotFoundError:
                fresh = False
            if not (fresh and rows and int(rows[-1]["chunk"]) >= first_chunk):
                continue  # compiling: SIGINT would land outside the loop that saves
            if len(rows) > seen_rows:
                seen_rows, row_time = len(rows), now
            total = total or planned_chunks(run_dir)
            if total is not None and len(rows) + 1 >= total:
                continue  # the chunk in flight is the last: let it finish and write its summary
            secs = [float(r["train_seconds"]) for r in rows[-4:]]
            steps = [b - a for a, b in zip(secs, secs[1:], strict=False)] or secs[:1]
            chunk = max(steps)
            if row_time + 2 * chunk + self.save_seconds > self.deadline:
                proc.send_signal(signal.SIGINT)
                interrupted = True

    def pack(self, out_dir: Path) -> Path:
        """Write OUT/campaign.tar.gz with the manifest, the log and each run's files (no checkpoints)."""
        out_dir.mkdir(parents=True, exist_ok=True)
        events = read_log(self.log_path)
        manifest = {"plan": str(_relative(self.plan.path)), "results": str(_relative(self.plan.results)),
                    "packed": datetime.now(UTC).isoformat(timespec="seconds"), "runs": {}}
        path = out_dir / TAR
        with tarfile.open(path, "w:gz") as tar:
            for entry in self.plan.entries:
                run_dir = self.plan.state / entry.name
                if not run_dir.is_dir() and not run_log(self.plan, entry).is_file():
                    continue  # not run on this machine
                st = status(self.plan, entry, events)
                st = "unfinished" if st == "todo" else st
                manifest["runs"][entry.name] = {"status": st, "experiment": entry.experiment,
                                                "frames": frames_done(run_dir), "of_frames": entry.frames}
                for name in KEEP_UNFINISHED if st == "unfinished" else KEEP_FINISHED:
                    src = run_log(self.plan, entry) if name == "run.log" else run_dir / name
                    if src.is_file():
                        tar.add(src, arcname=f"campaign/runs/{entry.name}/{name}")
            if self.log_path.exists():
                tar.add(self.log_path, arcname=f"campaign/{LOG}")
            data = json.dumps(manifest, indent=2).encode()
            info = tarfile.TarInfo("campaign/manifest.json")
            info.size, info.mtime = len(data), int(time.time())
            tar.addfile(info, io.BytesIO(data))
        size = path.stat().st_size
        print(f"campaign: wrote {path} ({size / 2**20:.2f} MiB)" +
              (f"; over the {TAR_LIMIT // 2**20} MiB a file may have to come back" if size > TAR_LIMIT else ""),
              flush=True)
        for name, r in manifest["runs"].items():
            print(f"campaign: {name}: {r['status']} at {r['frames']:,} of {r['of_frames']:,} frames", flush=True)
        return path


def pack_cache(cache: Path, out_dir: Path) -> Path | None:
    """Write the compilation cache as OUT/jaxcache.tgz (unpack it into .jaxcache/ and carry it); None if too big."""
    if not cache.is_dir():
        return None
    path = out_dir / "jaxcache.tgz"
    with tarfile.open(path, "w:gz") as tar:
        tar.add(cache, arcname=cache.name)
    if path.stat().st_size > TAR_LIMIT:
        path.unlink()
        print(f"campaign: the compilation cache is over {TAR_LIMIT // 2**20} MiB packed; not written", flush=True)
        return None
    print(f"campaign: wrote {path} ({path.stat().st_size / 2**20:.2f} MiB)", flush=True)
    return path


def _relative(path: Path) -> Path:
    try:
        return Path(path).resolve().relative_to(ROOT)
    except ValueError:
        return Path(path).resolve()


_PER_MEMBER: dict = {}


def footprint(entry: Entry, cfg) -> tuple[float, float]:
    """(device memory estimate, checkpoint size) of an entry's run in GiB, as `hyperjax run` reckons them: both
    are one member's times the member count (seeds x rates x schemes share every shape), one member's computed
    once per experiment and overrides."""
    from hyperjax import runner
    from hyperjax.rundir import Members

    key = (entry.experiment, entry.set)
    if key not in _PER_MEMBER:
        trainer, one = runner.make_train(cfg), Members(1, (cfg.lr,))
        need = runner.memory_estimate(trainer, one)
        _PER_MEMBER[key] = (need.device, need.checkpoint)
    members = Members(entry.seeds, entry.lrs or (cfg.lr,), entry.inits).size
    memory, state = _PER_MEMBER[key]
    return members * memory / 2**30, members * state / 2**30


def dry_run(plan: Plan, deadline_seconds: float, min_start_seconds: float, device_gib: float = 0.0,
            disk_gib: float = 0.0, parallel: int = 1) -> int:
    """Print what the next call would do; check every entry's experiment and overrides (2 if one is invalid), and
    with `device_gib` / `disk_gib` say where a run would not fit the device's memory (its 90% / `parallel` share
    when runs go side by side; all of it for an `alone` entry) or two of its checkpoints the disk (`hyperjax run`
    refuses such a run before compiling: the call goes on to the next entry). With `parallel` > 1, also name each
    `parallel` consecutive unfinished entries of one batch (`batches`) whose checkpoints, two each, would not fit
    the disk together: each run checks the disk for itself alone when it starts."""
    from hyperjax import experiments
    from hyperjax.config import ConfigError, apply_overrides

    events = read_log(plan.results / LOG) + read_log(plan.state / LOG)
    invalid, todo = 0, []
    checkpoints: dict[str, float] = {}  # one checkpoint's GiB of each unfinished entry
    for entry in plan.entries:
        try:
            cfg = apply_overrides(experiments.get(entry.experiment), [*entry.set, f"frames={entry.frames}"])
        except ConfigError as e:
            print(f"{entry.name}: invalid: {e}")
            invalid += 1
            continue
        if device_gib or disk_gib:
            memory, checkpoint = footprint(entry, cfg)
            over = [f"{what} {need:,.1f} GiB > {have:,.1f}" for what, need, have in
                    (("device memory", memory, device_gib * memory_fraction(sharing(entry, parallel))),
                     ("two checkpoints", 2 * checkpoint, disk_gib)) if have
                    and need > have]
            print(f"{entry.name}: device memory about {memory:,.1f} GiB, a checkpoint up to {checkpoint:,.1f} GiB"
                  + (f"; does not fit: {', '.join(over)}" if over else ""))
        st = status(plan, entry, events)
        run_dir = plan.state / entry.name
        if st != "todo":
            print(f"{entry.name}: {st}")
            continue
        if device_gib or disk_gib:
            checkpoints[entry.name] = checkpoint
        done = frames_done(run_dir) if has_checkpoint(run_dir) and same_run(run_dir, entry) else 0
        rows = metrics_rows(run_dir)
        rate = (int(rows[-1]["frames"]) / float(rows[-1]["train_seconds"])
                if rows and float(rows[-1]["train_seconds"]) > 0 else None)
        what = f"resume at {done:,} of {cfg.total_frames:,} frames" if done else \
            f"start: {cfg.total_frames:,} frames x {entry.seeds} seed(s), {cfg.num_chunks} chunks"
        alone = " (alone)" if entry.alone else ""
        print(f"{entry.name}: {what}{alone}; python -m hyperjax.cli {' '.join(entry.cli_args(run_dir, bool(done)))}")
        todo.append((entry, cfg.total_frames - done, rate))
    for batch in batches([e for e in plan.entries if e.name in checkpoints]) if parallel > 1 and disk_gib else []:
        window = min(parallel, len(batch))  # the runs of a batch that can be alive at once
        for i in range(len(batch) - window + 1 if window > 1 else 0):
            group = [e.name for e in batch[i:i + window]]
            need = sum(2 * checkpoints[n] for n in group)
            if need > disk_gib:
                print(f"side by side, {', '.join(group)} would need {need:,.1f} GiB of disk for two checkpoints "
                      f"each > {disk_gib:,.1f}")
    if todo:
        entry, frames_left, rate = todo[0]
        est = (f"about {min(frames_left, int(rate * (deadline_seconds - min_start_seconds))):,} frames of "
               f"{entry.name} at its logged {rate:,.0f} frames/s per seed" if rate else
               f"{entry.name} first (no logged rate yet: frames this call unknown)")
        print(f"next call: {len(todo)} unfinished entr{'y' if len(todo) == 1 else 'ies'}, in order; {est}; "
              f"then the next while {min_start_seconds:.0f} s or more remain of {deadline_seconds:.0f} s")
    else:
        print("next call: nothing to do, every entry is finished or failed")
    return 2 if invalid else 0


# ---------------------------------------------------------------------------------------------- collect

def collect(tar_path: Path, results: Path | None = None) -> int:
    """Write a returned tar's finished and failed runs into the results folder and append its log."""
    try:
        tar = tarfile.open(tar_path, "r:gz")
    except (OSError, tarfile.TarError) as e:
        raise UsageError(f"cannot open {tar_path}: {e}") from None
    with tar:
        files = {}
        for m in tar.getmembers():
            parts = Path(m.name).parts
            if not m.isfile() or len(parts) < 2 or parts[0] != "campaign" or ".." in parts \
                    or Path(m.name).is_absolute():
                continue
            files[Path(*parts[1:]).as_posix()] = tar.extractfile(m).read()
    if "manifest.json" not in files:
        raise UsageError(f"{tar_path} is not a campaign tar (no campaign/manifest.json)")
    try:
        manifest = json.loads(files["manifest.json"])
        runs = manifest["runs"]
        results = Path(results) if results else Path(manifest["results"])
    except (ValueError, KeyError, TypeError) as e:
        raise UsageError(f"{tar_path}: unreadable manifest ({e})") from None
    if not results.is_absolute():
        results = ROOT / results
    refused = 0
    for name, info in runs.items():
        if not NAME.match(name):
            raise UsageError(f"{tar_path}: bad run name {name!r} in the manifest")
        mine = {k.split("/", 2)[2]: v for k, v in files.items() if k.startswith(f"runs/{name}/")}
        if info.get("status") == "unfinished":
            print(f"{name}: unfinished at {info.get('frames', 0):,} of {info.get('of_frames', 0):,} frames; "
                  "not written")
            continue
        dest = results / name
        old = dest / "summary.json"
        if old.exists():
            if mine.get("summary.json") == old.read_bytes():
                print(f"{name}: already in {dest}")
            else:
                print(f"campaign: {name}: {dest} already holds a finished run; not overwritten", file=sys.stderr)
                refused += 1
            continue
        dest.mkdir(parents=True, exist_ok=True)
        for fname, data in mine.items():
            if "/" not in fname:
                (dest / fname).write_bytes(data)
        print(f"{name}: {info.get('status')} -> {dest}")
    new = [line for line in files.get(LOG, b"").decode().splitlines() if line.strip()]
    log = results / LOG
    have = set(log.read_text().splitlines()) if log.exists() else set()
    add = [line for line in new if line not in have]
    if add:
        results.mkdir(parents=True, exist_ok=True)
        with open(log, "a") as f:
            f.write("".join(line + "\n" for line in add))
    print(f"appended {len(add)} event(s) to {log}")
    return 1 if refused else 0


# ---------------------------------------------------------------------------------------------- command

def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    started = time.time()
    try:
        if argv[:1] == ["collect"]:
            p = _parser("campaign.py collect", "write a returned campaign tar's runs into the results folder")
            p.add_argument("tar", type=Path)
            p.add_argument("--results", type=Path, default=None, help="results folder (default: the plan's)")
            a = p.parse_args(argv[1:])
            return collect(a.tar, a.results)
        p = _parser("campaign.py", "run a plan's next unfinished entries within one device call")
        p.add_argument("plan", type=Path)
        p.add_argument("--out", type=Path, default=None, help="where campaign.tar.gz goes (default: $OUT)")
        p.add_argument("--deadline-seconds", type=float, default=540.0,
                       help="seconds after --since by which every run has stopped and saved (default 540: a 600 s "
                            "call less setup, packing and --grace-seconds)")
        p.add_argument("--since", type=float, default=started, help="epoch seconds the deadline counts from")
        p.add_argument("--save-seconds", type=float, default=30.0, help="allowance for the checkpoint after SIGINT")
        p.add_argument("--min-start-seconds", type=float, default=90.0,
                       help="start or resume no entry with less than this left (it compiles first)")
        p.add_argument("--parallel", type=int, default=1,
                       help="runs side by side (default 1); the next entry starts when a slot frees, each run may "
                            "take 90%% / N of the GPU's memory")
        p.add_argument("--grace-seconds", type=float, default=15.0,
                       help="a run still alive this long after the deadline is killed")
        p.add_argument("--state", type=Path, default=None,
                       help=f"run dirs and log on this machine (default {STATE_ROOT}/<plan file stem>)")
        p.add_argument("--pack-cache", action="store_true",
                       help="also write OUT/jaxcache.tgz, the compilation cache, for a later fresh machine (carry it "
                            "unpacked in .jaxcache/); skipped when over 16 MiB")
        p.add_argument("--dry-run", action="store_true", help="print what the next call would do; run nothing")
        p.add_argument("--device-gib", type=float, default=78.0,
                       help="dry run: the device memory every entry must fit (default 78: an H100; 0: no check)")
        p.add_argument("--disk-gib", type=float, default=64.0,
                       help="dry run: the disk two checkpoints of every entry must fit (default 64: the device "
                            "machine's; 0: no check)")
        a = p.parse_args(argv)
        if a.parallel < 1:
            raise UsageError(f"--parallel must be 1 or more, got {a.parallel}")
        plan = load_plan(a.plan, a.state)
        if a.dry_run:
            return dry_run(plan, a.deadline_seconds - (started - a.since), a.min_start_seconds, a.device_gib,
                           a.disk_gib, a.parallel)
        out = a.out or (Path(os.environ["OUT"]) if os.environ.get("OUT") else None)
        if out is None:
            raise UsageError("no output folder: pass --out DIR or set $OUT")
        cache = Path(os.environ.setdefault("JAX_COMPILATION_CACHE_DIR", "/tmp/hyperjax_jax_cache"))
        carried = ROOT / ".jaxcache" / cache.name  # a cache an earlier call returned (see reproduce_gpu.sh)
        if carried.is_dir() and not cache.exists():
            shutil.copytree(carried, cache)
        campaign = Campaign(plan, deadline=a.since + a.deadline_seconds, save_seconds=a.save_seconds,
                            min_start_seconds=a.min_start_seconds, grace_seconds=a.grace_seconds,
                            parallel=a.parallel)
        try:
            campaign.run_all()
        finally:
            campaign.pack(out)
            if a.pack_cache:
                pack_cache(cache, out)
        return 0
    except UsageError as e:
        print(f"campaign: error: {e}", file=sys.stderr)
        return 2


class _Parser(argparse.ArgumentParser):
    def error(self, message):
        raise UsageError(message)


def _parser(prog: str, description: str) -> argparse.ArgumentParser:
    return _Parser(prog=prog, description=description)


if __name__ == "__main__":
    sys.exit(main())
