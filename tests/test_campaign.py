"""The GPU campaign runner (benchmarks/campaign.py): deadlines interrupt runs with a checkpoint, the next call
resumes them, the tar carries what each run keeps, collect fills the results folder without overwriting."""

import importlib.util
import json
import subprocess
import sys
import tarfile
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
SCRIPT = ROOT / "benchmarks" / "campaign.py"
TINY = ["num_envs=16", "num_steps=60", "updates_per_chunk=1", "ppo_epochs=1", "num_minibatches=1"]


def _load():
    spec = importlib.util.spec_from_file_location("campaign", SCRIPT)
    module = importlib.util.module_from_spec(spec)
    sys.modules["campaign"] = module  # dataclasses look their module up
    spec.loader.exec_module(module)
    return module


campaign = _load()


def _events(tar_path):
    with tarfile.open(tar_path) as tar:
        names = set(tar.getnames())
        log = tar.extractfile("campaign/campaign_log.jsonl").read().decode()
        manifest = json.loads(tar.extractfile("campaign/manifest.json").read())
    return names, [json.loads(x) for x in log.splitlines()], manifest


def _text(out, member):
    with tarfile.open(out / "campaign.tar.gz") as tar:
        return tar.extractfile(member).read().decode()


def test_two_calls_interrupt_resume_finish_and_collect(tmp_path, monkeypatch, capsys):
    # one compilation serves all three CLI runs (same program)
    monkeypatch.setenv("JAX_COMPILATION_CACHE_DIR", str(tmp_path / "jaxcache"))
    monkeypatch.setenv("JAX_PLATFORMS", "cpu")
    results = tmp_path / "results"
    plan = tmp_path / "grid_pair.json"
    plan.write_text(json.dumps({"results": str(results), "set": TINY, "entries": [
        {"name": "long", "experiment": "grid_rl2", "frames": 960 * 60, "seeds": 1},  # 60 chunks
        {"name": "short", "experiment": "grid_rl2", "frames": 960 * 3, "seeds": 1, "set": ["lr=1e-3"]},
    ]}))
    state = tmp_path / "state"
    common = [str(plan), "--state", str(state), "--save-seconds", "0", "--min-start-seconds", "0"]

    # call 1: the deadline has passed by the first chunk: 'long' is stopped with a checkpoint, 'short' waits
    assert campaign.main([*common, "--out", str(tmp_path / "out1"), "--deadline-seconds", "1",
                          "--grace-seconds", "300"]) == 0
    names, events, manifest = _events(tmp_path / "out1" / "campaign.tar.gz")
    assert [(e["entry"], e["event"]) for e in events] == [("long", "started"), ("long", "interrupted")]
    assert events[1]["exit_code"] == 130 and 0 < events[1]["frames"] < 960 * 60
    assert manifest["runs"] == {"long": {"status": "unfinished", "experiment": "grid_rl2",
                                         "frames": events[1]["frames"], "of_frames": 57600}}
    assert {"campaign/runs/long/metrics.csv", "campaign/runs/long/config.json",
            "campaign/runs/long/run.log"} <= names
    assert not any("checkpoint" in n or "summary" in n for n in names)

    # the dry run of the next call names the resume
    assert campaign.main([*common, "--dry-run"]) == 0
    out = capsys.readouterr().out
    assert f"long: resume at {events[1]['frames']:,} of 57,600 frames" in out and "--resume" in out
    assert "short: start: 2,880 frames x 1 seed(s), 3 chunks" in out

    # call 2, as short: the resumed run is stopped again, after a chunk of its own (not while compiling)
    assert campaign.main([*common, "--out", str(tmp_path / "out2"), "--deadline-seconds", "1",
                          "--grace-seconds", "300"]) == 0
    _, events, _ = _events(tmp_path / "out2" / "campaign.tar.gz")
    assert [(e["entry"], e["event"]) for e in events[2:]] == [("long", "resumed"), ("long", "interrupted")]
    assert events[2]["frames"] == events[1]["frames"] < events[3]["frames"] < 57600
    assert events[3]["exit_code"] == 130 and events[3]["chunks_this_call"] >= 1

    # call 3: 'long' resumes where it stopped and finishes, then 'short' runs
    assert campaign.main([*common, "--out", str(tmp_path / "out3"), "--deadline-seconds", "400",
                          "--pack-cache"]) == 0
    with tarfile.open(tmp_path / "out3" / "jaxcache.tgz") as tar:  # what a fresh machine can start from
        assert any(n.startswith("jaxcache/jit_run_chunk") for n in tar.getnames())
    names, events, manifest = _events(tmp_path / "out3" / "campaign.tar.gz")
    assert [(e["entry"], e["event"]) for e in events[4:]] == [
        ("long", "resumed"), ("long", "finished"), ("short", "started"), ("short", "finished")]
    assert events[4]["frames"] == events[3]["frames"]
    assert events[5]["frames"] == 57600 and events[7]["frames"] == 2880
    assert {r["status"] for r in manifest["runs"].values()} == {"finished"}
    for run in ("long", "short"):
        for f in ("summary.json", "metrics.csv", "config.json", "curve.png", "run.log"):
            assert f"campaign/runs/{run}/{f}" in names
    # the resumed run's metrics hold every chunk once
    with tarfile.open(tmp_path / "out3" / "campaign.tar.gz") as tar:
        rows = tar.extractfile("campaign/runs/long/metrics.csv").read().decode().splitlines()[1:]
    assert [int(r.split(",")[0]) for r in rows] == list(range(60))

    # collect writes both runs and the log; collecting the same tar again changes nothing
    assert campaign.main(["collect", str(tmp_path / "out3" / "campaign.tar.gz")]) == 0
    summary = json.loads((results / "short" / "summary.json").read_text())
    assert summary["lrs"] == [1e-3] and summary["frames"] == 2880
    assert (results / "long" / "curve.png").stat().st_size > 0
    log = (results / "campaign_log.jsonl").read_text().splitlines()
    assert len(log) == 8
    assert campaign.main(["collect", str(tmp_path / "out3" / "campaign.tar.gz")]) == 0
    assert (results / "campaign_log.jsonl").read_text().splitlines() == log

    # a third call has nothing to do: both are finished in the results folder
    capsys.readouterr()
    assert campaign.main([*common, "--dry-run"]) == 0
    assert "nothing to do" in capsys.readouterr().out

    # a different finished run in the results folder is never overwritten
    (results / "short" / "summary.json").write_text('{"other": 1}')
    assert campaign.main(["collect", str(tmp_path / "out3" / "campaign.tar.gz")]) == 1
    assert "already holds a finished run" in capsys.readouterr().err
    assert (results / "short" / "summary.json").read_text() == '{"other": 1}'


def test_failed_entry_is_logged_and_skipped(tmp_path, monkeypatch):
    monkeypatch.setenv("JAX_PLATFORMS", "cpu")
    plan = tmp_path / "p.json"  # frames below num_envs * num_steps: the CLI refuses it (exit 2)
    plan.write_text(json.dumps({"results": str(tmp_path / "r"), "entries": [
        {"name": "bad", "experiment": "grid_rl2", "frames": 10, "seeds": 1}]}))
    args = [str(plan), "--state", str(tmp_path / "s"), "--min-start-seconds", "0"]
    assert campaign.main([*args, "--out", str(tmp_path / "o1")]) == 0
    names, events, manifest = _events(tmp_path / "o1" / "campaign.tar.gz")
    assert [(e["event"], e.get("exit_code")) for e in events] == [("started", None), ("failed", 2)]
    assert manifest["runs"]["bad"]["status"] == "failed"
    assert "campaign/runs/bad/run.log" in names and "frames" in _text(tmp_path / "o1", "campaign/runs/bad/run.log")
    assert campaign.main([*args, "--out", str(tmp_path / "o2")]) == 0  # not retried
    _, events, _ = _events(tmp_path / "o2" / "campaign.tar.gz")
    assert len(events) == 2


def test_parallel_runs_side_by_side_and_start_as_slots_free(tmp_path, monkeypatch):
    monkeypatch.setenv("JAX_PLATFORMS", "cpu")
    monkeypatch.delenv("XLA_PYTHON_CLIENT_MEM_FRACTION", raising=False)
    plan = tmp_path / "p.json"  # three entries the CLI refuses (frames below one update): quick, no compile
    plan.write_text(json.dumps({"results": str(tmp_path / "r"), "entries": [
        {"name": n, "experiment": "grid_rl2", "frames": 10, "seeds": 1} for n in ("a", "b", "c")]}))
    assert campaign.main([str(plan), "--state", str(tmp_path / "s"), "--min-start-seconds", "0", "--parallel", "2",
                          "--out", str(tmp_path / "o")]) == 0
    _, events, manifest = _events(tmp_path / "o" / "campaign.tar.gz")
    order = [(e["entry"], e["event"]) for e in events]
    # both slots taken before either run ends (each start is logged from its own thread, in either order)
    assert set(order[:2]) == {("a", "started"), ("b", "started")}
    assert order.index(("c", "started")) > min(order.index(("a", "failed")), order.index(("b", "failed")))
    assert sorted(order) == sorted((n, ev) for n in "abc" for ev in ("started", "failed"))
    assert {r["status"] for r in manifest["runs"].values()} == {"failed"}

    loaded = campaign.load_plan(plan, tmp_path / "s")
    make = lambda n: campaign.Campaign(loaded, deadline=0, save_seconds=0, min_start_seconds=0, grace_seconds=0,
                                       parallel=n)
    first = loaded.entries[0]
    assert "XLA_PYTHON_CLIENT_MEM_FRACTION" not in make(1).run_env(first)
    assert make(3).run_env(first)["XLA_PYTHON_CLIENT_MEM_FRACTION"] == "0.300"
    monkeypatch.setenv("XLA_PYTHON_CLIENT_MEM_FRACTION", "0.2")  # the caller's own setting stands
    assert make(3).run_env(first)["XLA_PYTHON_CLIENT_MEM_FRACTION"] == "0.2"
    assert campaign.main([str(plan), "--parallel", "0", "--out", str(tmp_path / "o")]) == 2


def test_an_alone_entry_runs_by_itself(tmp_path, monkeypatch):
    """Under --parallel 2, an `alone` entry waits for the runs before it and holds back the ones after it, and
    gets all of the GPU's memory; the entries after it share the GPU again."""
    monkeypatch.setenv("JAX_PLATFORMS", "cpu")
    monkeypatch.delenv("XLA_PYTHON_CLIENT_MEM_FRACTION", raising=False)
    plan = tmp_path / "p.json"  # entries the CLI refuses (frames below one update): quick, no compile
    plan.write_text(json.dumps({"results": str(tmp_path / "r"), "entries": [
        {"name": n, "experiment": "grid_rl2", "frames": 10, "seeds": 1, **({"alone": True} if n == "b" else {})}
        for n in ("a", "b", "c", "d")]}))
    assert campaign.main([str(plan), "--state", str(tmp_path / "s"), "--min-start-seconds", "0", "--parallel", "2",
                          "--out", str(tmp_path / "o")]) == 0
    _, events, _ = _events(tmp_path / "o" / "campaign.tar.gz")
    order = [(e["entry"], e["event"]) for e in events]
    assert order[:4] == [("a", "started"), ("a", "failed"), ("b", "started"), ("b", "failed")]
    # side by side again after it (each start is logged from its own thread, in either order)
    assert set(order[4:6]) == {("c", "started"), ("d", "started")}

    loaded = campaign.load_plan(plan, tmp_path / "s")
    assert [[e.name for e in b] for b in campaign.batches(list(loaded.entries))] == [["a"], ["b"], ["c", "d"]]
    call = campaign.Campaign(loaded, deadline=0, save_seconds=0, min_start_seconds=0, grace_seconds=0, parallel=2)
    a, b = loaded.entries[:2]
    assert "XLA_PYTHON_CLIENT_MEM_FRACTION" not in call.run_env(b)
    assert call.run_env(a)["XLA_PYTHON_CLIENT_MEM_FRACTION"] == "0.450"


@pytest.mark.parametrize("plan, message", [
    ("[1, 2]", "must be a JSON object"),
    ('{"results": "r"}', "'entries' must be a non-empty list"),
    ('{"results": "r", "entries": [{"name": "a", "experiment": "x", "frames": 1.5, "seeds": 1}]}',
     "'frames' must be a positive integer, got 1.5"),
    ('{"results": "r", "entries": [{"name": "a", "experiment": "x", "frames": 7.5e7, "seeds": 1, "sets": []}]}',
     "unknown key 'sets'"),
    ('{"results": "r", "entries": [{"name": "a b", "experiment": "x", "frames": 1, "seeds": 1}]}',
     "name 'a b' must be"),
    ('{"results": "r", "entries": [{"name": "a", "experiment": "x", "frames": 1, "seeds": 1, "set": ["lr"]}]}',
     "'lr' is not KEY=VALUE"),
    ('{"results": "r", "entries": [{"name": "a", "experiment": "x", "frames": 1, "seeds": 1},'
     ' {"name": "a", "experiment": "y", "frames": 1, "seeds": 1}]}', "name 'a' is used twice"),
    ('{"results": "r", "entries": [{"name": "a", "experiment": "x", "frames": 1, "seeds": 1, "alone": 1}]}',
     "'alone' must be true or false"),
    ("{not json", "is not valid JSON"),
])
def test_bad_plan_is_rejected_with_one_line(tmp_path, plan, message):
    path = tmp_path / "plan.json"
    path.write_text(plan)
    r = subprocess.run([sys.executable, str(SCRIPT), str(path), "--dry-run"], capture_output=True, text=True,
                       timeout=60)
    assert r.returncode == 2 and r.stdout == ""
    assert len(r.stderr.strip().splitlines()) == 1 and message in r.stderr and "Traceback" not in r.stderr


def test_committed_plans_parse():
    for path in (ROOT / "benchmarks" / "plans").glob("*.json"):
        plan = campaign.load_plan(path)
        assert plan.entries and plan.results.is_relative_to(ROOT / "results")
    table1 = campaign.load_plan(ROOT / "benchmarks" / "plans" / "table1_faithful.json")
    assert table1.entries[0].experiment == "cheetah_dir_standard"
    assert all(e.seeds == 5 for e in table1.entries)
    assert {e.frames for e in table1.entries if e.experiment.startswith("humanoid")} == {100_000_000}
    assert {e.frames for e in table1.entries if not e.experiment.startswith("humanoid")} == {75_000_000}


def test_dry_run_says_which_entries_fit_the_device_machine(capsys):
    """The dry run reckons each entry's device memory and checkpoint size as `hyperjax run` does (the short
    Table 1 plan is meant for one H100 machine: every entry fits), and names an entry that does not fit."""
    for name in ("table1_short", "grid_faithful"):
        assert campaign.main([str(ROOT / "benchmarks" / "plans" / f"{name}.json"), "--dry-run"]) == 0
        lines = [x for x in capsys.readouterr().out.splitlines() if "device memory about" in x]
        assert len(lines) == len(campaign.load_plan(ROOT / "benchmarks" / "plans" / f"{name}.json").entries)
        assert not any("does not fit" in x for x in lines), lines
    plan = campaign.load_plan(ROOT / "benchmarks" / "plans" / "table1_short.json")
    hn = next(e for e in plan.entries if e.name == "cheetah_dir_hn")
    from hyperjax import experiments
    from hyperjax.config import apply_overrides
    memory, checkpoint = campaign.footprint(hn, apply_overrides(experiments.get(hn.experiment), list(hn.set)))
    assert 0 < checkpoint < memory  # 30 members: a checkpoint holds the state, the device also the rollouts
    assert campaign.main([str(ROOT / "benchmarks" / "plans" / "table1_short.json"), "--dry-run", "--disk-gib",
                          f"{checkpoint:.3f}"]) == 0
    out = capsys.readouterr().out
    assert f"cheetah_dir_hn: device memory about {memory:,.1f} GiB, a checkpoint up to {checkpoint:,.1f} GiB; " \
        f"does not fit: two checkpoints {2 * checkpoint:,.1f} GiB > {checkpoint:,.1f}" in out, out


def test_dry_run_of_a_parallel_call_checks_memory_shares_and_the_disk_together(capsys):
    """Under --parallel N each run gets 90% / N of the device's memory, and N runs side by side write their
    checkpoints to one disk, where each run checked the disk for itself alone."""
    from hyperjax import experiments
    from hyperjax.config import apply_overrides

    path = ROOT / "benchmarks" / "plans" / "table1_short.json"
    plan = campaign.load_plan(path)
    hn, standard, film = (next(e for e in plan.entries if e.name == n)
                          for n in ("ant_dir_hn", "ant_dir_standard", "ant_dir_film"))
    assert hn.alone and not standard.alone and not film.alone
    size = lambda e: campaign.footprint(e, apply_overrides(experiments.get(e.experiment), list(e.set)))
    (m_hn, c_hn), (_, c_std), (m_film, c_film) = (size(e) for e in (hn, standard, film))
    disk = 2 * c_film + c_std  # each fits alone, the two side by side do not
    device = 2 * m_film / 0.9 * 0.99  # the FiLM program fits the whole device, not its half
    assert campaign.main([str(path), "--dry-run", "--parallel", "2", "--disk-gib", f"{disk:.3f}", "--device-gib",
                          f"{device:.3f}"]) == 0
    out = capsys.readouterr().out
    assert f"ant_dir_film: device memory about {m_film:,.1f} GiB, a checkpoint up to {c_film:,.1f} GiB; does not " \
        f"fit: device memory {m_film:,.1f} GiB > {device * 0.9 / 2:,.1f}\n" in out, out
    assert f"side by side, ant_dir_standard, ant_dir_film would need {2 * (c_std + c_film):,.1f} GiB of disk" in out
    assert "side by side, ant_dir_hn" not in out and ", walker_hn" not in out  # an alone entry shares nothing
    device = 2 * m_hn / 0.9 * 0.99  # the HN program fits the whole device, not its half: alone, it gets all of it
    assert campaign.main([str(path), "--dry-run", "--parallel", "2", "--device-gib", f"{device:.3f}"]) == 0
    out = capsys.readouterr().out
    assert f"ant_dir_hn: device memory about {m_hn:,.1f} GiB, a checkpoint up to {c_hn:,.1f} GiB\n" in out, out
    assert campaign.main([str(path), "--dry-run", "--disk-gib", f"{disk:.3f}"]) == 0  # one at a time: no such line
    assert "side by side" not in capsys.readouterr().out


def test_collect_rejects_a_foreign_tar(tmp_path):
    bad = tmp_path / "x.tar.gz"
    with tarfile.open(bad, "w:gz") as tar:
        tar.add(SCRIPT, arcname="something/else.py")
    r = subprocess.run([sys.executable, str(SCRIPT), "collect", str(bad)], capture_output=True, text=True, timeout=60)
    assert r.returncode == 2 and "not a campaign tar" in r.stderr and len(r.stderr.strip().splitlines()) == 1


def test_status_rules(tmp_path):
    plan = campaign.Plan(path=tmp_path / "p.json", results=tmp_path / "results", state=tmp_path / "state",
                         entries=(campaign.Entry("a", "grid_rl2", 1000, 1),))
    entry = plan.entries[0]
    killed = {"entry": "a", "event": "killed", "chunks_this_call": 0}
    assert campaign.status(plan, entry, []) == "todo"
    assert campaign.status(plan, entry, [killed]) == "todo"  # e.g. compiling past the deadline: once more
    assert campaign.status(plan, entry, [killed, {**killed, "chunks_this_call": 3}]) == "todo"  # it progressed
    assert campaign.status(plan, entry, [killed, killed]) == "failed"
    late = {**killed, "had_seconds": campaign.STUCK_SECONDS - 1}  # started near the deadline, killed compiling
    assert campaign.status(plan, entry, [late, late, killed]) == "todo"
    assert campaign.status(plan, entry, [late, {**killed, "had_seconds": campaign.STUCK_SECONDS}, killed]) == "failed"
    assert campaign.status(plan, entry, [{"entry": "b", "event": "failed"}]) == "todo"
    (plan.state / "a").mkdir(parents=True)
    (plan.state / "a" / "summary.json").write_text("{}")
    assert campaign.status(plan, entry, []) == "finished"
    assert campaign.status(plan, entry, [{"entry": "a", "event": "failed", "exit_code": 3}]) == "failed"


def test_an_edited_entry_starts_over(tmp_path):
    entry = campaign.Entry("a", "grid_rl2", 1000, 2)
    (tmp_path / "checkpoints" / "5").mkdir(parents=True)
    assert campaign.has_checkpoint(tmp_path) and not campaign.same_run(tmp_path, entry)  # no config.json
    (tmp_path / "config.json").write_text(json.dumps({"experiment": "grid_rl2", "frames": 1000, "seeds": 2}))
    assert campaign.same_run(tmp_path, entry)
    assert not campaign.same_run(tmp_path, campaign.Entry("a", "grid_rl2", 2000, 2))
    assert campaign.Entry("a", "grid_rl2", 1000, 2).cli_args(tmp_path, resume=True)[-1] == "--resume"
