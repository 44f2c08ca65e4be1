"""The report: t-test bolding on numbers with a known answer, and the table from run directories."""

import json

import numpy as np

from hyperjax.metrics_log import curve_mean_se, curve_points
from hyperjax.report import bold_set, curves_figure, load_runs, report, split_name


def test_bold_keeps_best_and_ties_drops_clear_losers():
    samples = {
        "best": np.array([36.9, 36.7, 36.8, 36.6, 37.0]),
        "tie": np.array([36.5, 36.9, 36.4, 37.1, 36.6]),  # p ~ 0.5 against best
        "worse": np.array([32.0, 32.4, 31.8, 32.2, 32.1]),  # p < 1e-8
    }
    assert bold_set(samples) == {"best", "tie"}


def test_curve_band_ignores_chunks_without_trials_silently():
    import warnings

    r = np.array([[np.nan, np.nan, np.nan], [1.0, np.nan, 3.0], [1.0, 2.0, 3.0], [5.0, np.nan, np.nan]])
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # no "mean of empty slice" from the first MuJoCo chunks
        mean, se = curve_mean_se(r)
    assert np.isnan(mean[0]) and se[0] == 0
    np.testing.assert_allclose(mean[1:], [2.0, 2.0, 5.0])
    np.testing.assert_allclose(se[1:], [np.std([1, 3], ddof=1) / np.sqrt(2), np.std([1, 2, 3], ddof=1) / np.sqrt(3), 0])


def lockstep_returns(chunks: int = 97, every: int = 4, seeds: int = 3) -> tuple[np.ndarray, np.ndarray]:
    """Chunks of one 100-step update with 400-step trials and every env in step (Cheetah-Dir: no early
    termination): a return in every 4th chunk only, rising over training."""
    frames = 204_800 * np.arange(1, chunks + 1)
    returns = np.full((chunks, seeds), np.nan)
    done = np.arange(chunks) % every == every - 2  # the last chunk (96) has none
    returns[done] = np.arange(done.sum())[:, None] * 10.0 + np.arange(seeds)[None]
    return frames, returns


def test_final_metric_uses_the_last_chunk_with_trials_when_the_last_1pc_has_none():
    from hyperjax.runner import final_metric

    frames, returns = lockstep_returns()
    assert np.isnan(returns[-1]).all()  # the last 1% (one chunk) finished no trial
    np.testing.assert_allclose(final_metric(frames, returns), returns[94])  # the last chunk that did
    # a window that holds chunks with trials averages those (and only those)
    np.testing.assert_allclose(final_metric(frames, returns, fraction=0.1), np.nanmean(returns[-9:], axis=0))
    returns[:, 1] = np.nan  # a member that never finished a trial has no value; the others are unaffected
    out = final_metric(frames, returns)
    assert np.isnan(out[1]) and np.allclose(out[[0, 2]], returns[94, [0, 2]])


def test_curve_joins_only_the_chunks_with_trials():
    frames, returns = lockstep_returns()
    x, mean, se = curve_points(frames, returns)
    assert len(x) == 24 and np.isfinite(mean).all()
    done = np.isfinite(returns[:, 0])
    np.testing.assert_array_equal(x, frames[done])
    np.testing.assert_allclose(mean, returns[done].mean(axis=1))
    assert se.shape == mean.shape


def test_bold_threshold_is_two_tailed_p_005():
    from scipy import stats

    rng = np.random.default_rng(0)
    a = rng.normal(0, 1, 5)
    for shift in np.linspace(0.2, 3.0, 15):
        b = a - shift + rng.normal(0, 0.3, 5)
        p = stats.ttest_ind(a, b).pvalue
        expect = {"a", "b"} if p >= 0.05 else {"a"}
        assert bold_set({"a": a, "b": b}) == expect


def test_split_name():
    assert split_name("cheetah_dir_film_bias") == ("cheetah_dir", "film_bias")
    assert split_name("grid_bias") == ("grid", "bias")
    assert split_name("grid_rl2") == ("grid", "rl2")
    assert split_name("other") is None


def fake_run(root, experiment, per_seed, config=None, folder=None, frames_done=2000, stopped=None, success=None,
             summary=None):
    d = root / (folder or experiment)
    d.mkdir(parents=True)
    frames = [1000, 2000]
    cols = [f"return_seed_{i}" for i in range(len(per_seed))]
    lines = ["chunk,frames,return_mean,return_se," + ",".join(cols)]
    for c, f in enumerate(frames):
        lines.append(f"{c},{f},0,0," + ",".join(str(x * (c + 1) / 2) for x in per_seed))
    (d / "metrics.csv").write_text("\n".join(lines) + "\n")
    (d / "config.json").write_text(json.dumps({"experiment": experiment, **(config or {})}))
    (d / "summary.json").write_text(json.dumps({
        "experiment": experiment, "frames": frames_done, "lrs": [1e-3], "device": "cpu:cpu",
        "return_per_member": {f"seed_{i}": x for i, x in enumerate(per_seed)},
        **({"success_per_member": {f"seed_{i}": x for i, x in enumerate(success)}} if success else {}),
        **({"stopped": stopped} if stopped else {}), **(summary or {})}))


def test_report_writes_table_beside_paper(tmp_path):
    fake_run(tmp_path / "runs", "grid_bias", [36.9, 36.7, 36.8])
    fake_run(tmp_path / "runs", "grid_kaiming", [30.0, 31.0, 29.5])
    path = report(tmp_path / "runs", tmp_path / "out")
    md = path.read_text()
    assert "| HN Bias-HyperInit | **36.8 ± 0.1** | 36.7 ± 0.2 |" in md
    assert "| HN Kaiming | 30.2 ± 0.4 | 32.1 ± 1.2 |" in md
    assert (tmp_path / "out" / "curves.png").stat().st_size > 0
    assert (tmp_path / "out" / "table1.png").stat().st_size > 0


def test_a_one_scheme_run_is_reported_as_its_scheme(tmp_path):
    """`hyperjax run grid_bias --inits kaiming` names its members seed_<i> (no scheme prefix): the report takes the
    method from the run's one scheme, not from the experiment's name."""
    fake_run(tmp_path / "runs", "grid_bias", [30.0, 31.0, 29.5], {"architecture": "hypernetwork", "init": "kaiming"},
             folder="grid_hn_kaiming", summary={"inits": ["kaiming"]})
    fake_run(tmp_path / "runs", "grid_film_bias", [20.0, 21.0, 22.0], {"architecture": "film", "init": "normc"},
             folder="grid_film_normc", summary={"inits": ["normc"]})
    assert {(r.method, r.config["init"]) for r in load_runs(tmp_path / "runs")} == {("kaiming", "kaiming"),
                                                                                     ("film_normc", "normc")}
    md = report(tmp_path / "runs", tmp_path / "out").read_text()
    table = md.split("\n\n")[1]
    assert "| HN Kaiming | **30.2 ± 0.4** | 32.1 ± 1.2 |" in table and "| FiLM Normc | 21.0 ± 0.6 |" in table
    assert "Bias-HyperInit" not in table


def test_report_names_diverged_seeds_and_never_bolds_them(tmp_path):
    nan = float("nan")
    fake_run(tmp_path / "runs", "grid_bias", [30.0, 31.0, nan])
    fake_run(tmp_path / "runs", "grid_hfi", [20.0, 21.0, 22.0])
    fake_run(tmp_path / "runs", "grid_kaiming", [nan, nan, nan], frames_done=1000, stopped="every member diverged")
    md = report(tmp_path / "runs", tmp_path / "out").read_text()
    assert "| HN Bias-HyperInit | **30.5 ± 0.5** (1/3 diverged) |" in md  # mean over the 2 seeds that did not
    assert "| HN HFI | 21.0 ± 0.6 |" in md
    assert "| HN Kaiming | diverged (3/3 seeds) |" in md
    # the budget is that of the runs that went on; the stopped run is named with the frames it reached
    assert "* Grid-World: 2,000 frames, 3 seeds, on cpu:cpu; HN Kaiming stopped after 1,000 frames " \
        "(every seed diverged)." in md


def test_scaling_plot_over_base_sizes_and_table_keeps_the_registered_size(tmp_path):
    from hyperjax import experiments
    from hyperjax.report import load_runs, scaling_points, table1

    for size, per_seed in (("XS", [36.0, 36.4]), ("M", [30.0, 31.0]), ("XL", [33.0, 34.0])):
        config = experiments.get("grid_bias").replace(base_size=size).to_dict()
        fake_run(tmp_path / "runs", "grid_bias", per_seed, config, folder=f"grid_bias_{size}")
    runs = load_runs(tmp_path / "runs")
    points = scaling_points(runs)["grid"]["bias"]
    assert [p[0] for p in points] == ["XS", "M", "XL"]
    totals = [p[1] for p in points]
    assert totals == sorted(totals) and totals[0] > 10_000  # a hypernetwork of XS already has 10^4+ parameters
    assert points[1][2:] == (30.5, 0.5)
    _, _, _, cells = table1(runs)
    assert cells[("bias", "grid")].config["base_size"] == "XS"  # grid_bias is registered at XS
    report(tmp_path / "runs", tmp_path / "out")
    assert (tmp_path / "out" / "scaling.png").stat().st_size > 0


def test_chunks_without_finished_trials_log_no_nan_returns(tmp_path, caplog):
    import logging

    from hyperjax.metrics_log import MetricsLog
    from hyperjax.train import METRIC_KEYS

    log = MetricsLog(tmp_path, ["seed_0", "seed_1"])
    metrics = {k: np.float32(0.5) for k in METRIC_KEYS} | {"trials": np.array([0, 0])}
    with caplog.at_level(logging.WARNING):
        log.write(chunk=0, frames=100, returns=np.array([np.nan, np.nan]), metrics=metrics, sps=1.0, train_seconds=1.0)
        log.write(chunk=1, frames=200, returns=np.array([2.0, np.nan]), metrics=metrics | {"trials": np.array([3, 0])},
                  sps=1.0, train_seconds=2.0)
    log.close()
    assert not [r for r in caplog.records if "NaN" in r.getMessage()]  # tensorboardX warns on every NaN scalar
    rows = (tmp_path / "metrics.csv").read_text().splitlines()
    assert rows[1].split(",")[2] == "nan" and rows[2].split(",")[2] == "2"  # the CSV keeps the gap as nan


def test_curves_keep_one_colour_per_method_across_panels(tmp_path):
    nan = float("nan")
    fake_run(tmp_path, "grid_kaiming", [nan, nan])  # every seed diverged: no line, no legend entry
    fake_run(tmp_path, "grid_hfi", [30.0, 31.0])
    fake_run(tmp_path, "grid_bias", [32.0, 33.0])
    fake_run(tmp_path, "cheetah_dir_bias", [500.0, 600.0])  # no hfi here: bias must not take hfi's colour
    fig = curves_figure(load_runs(tmp_path), ["grid", "cheetah_dir"])
    colours = [{line.get_label(): line.get_color() for line in ax.get_lines()} for ax in fig.axes]
    assert set(colours[0]) == {"HN HFI", "HN Bias-HyperInit"} and set(colours[1]) == {"HN Bias-HyperInit"}
    assert colours[1]["HN Bias-HyperInit"] == colours[0]["HN Bias-HyperInit"] != colours[0]["HN HFI"]
    legend = [t.get_text() for t in fig.axes[-1].get_legend().get_texts()]
    assert legend == ["HN HFI", "HN Bias-HyperInit"]


def test_report_skips_a_bad_run_with_one_warning_and_reports_the_rest(tmp_path, capsys):
    fake_run(tmp_path / "runs", "grid_bias", [36.9, 36.7, 36.8])
    fake_run(tmp_path / "runs", "grid_hfi", [36.0, 36.1, 36.2])
    (tmp_path / "runs" / "grid_hfi" / "summary.json").write_text('{"experiment": "grid_hfi", "fra')
    fake_run(tmp_path / "runs", "grid_kaiming", [30.0, 31.0, 29.5])
    (tmp_path / "runs" / "grid_kaiming" / "metrics.csv").write_text("chunk,frames\nnot,numbers\n")
    md = report(tmp_path / "runs", tmp_path / "out").read_text()
    assert "HN Bias-HyperInit" in md and "HN HFI" not in md and "HN Kaiming" not in md
    warnings = capsys.readouterr().err.strip().splitlines()
    assert len(warnings) == 2 and all(w.startswith("hyperjax: warning: skipped ") for w in warnings)
    assert "grid_hfi" in warnings[0] and "summary.json is unreadable" in warnings[0]
    assert "grid_kaiming" in warnings[1] and "metrics.csv is unreadable" in warnings[1]


def test_report_goes_beside_its_runs_by_default(tmp_path, capsys):
    """Without --out the report is written to RUNS/report, so reports of two folders never overwrite each other
    (and a second report of the same folder reads the same runs)."""
    from hyperjax.cli import main

    for folder in ("a", "b"):
        fake_run(tmp_path / folder, "grid_bias", [36.9, 36.7, 36.8] if folder == "a" else [30.0, 31.0, 29.5])
        assert main(["report", str(tmp_path / folder)]) == 0
    assert "36.8" in (tmp_path / "a" / "report" / "table1.md").read_text()
    assert "30.2" in (tmp_path / "b" / "report" / "table1.md").read_text()
    assert main(["report", str(tmp_path / "a")]) == 0
    assert f"wrote {tmp_path / 'a' / 'report' / 'table1.md'}" in capsys.readouterr().out


def test_report_of_runs_outside_table_1_says_so_with_exit_2(tmp_path, capsys):
    from hyperjax.cli import main

    fake_run(tmp_path / "runs", "grid_rl2", [20.0, 21.0])
    fake_run(tmp_path / "runs", "other_experiment", [1.0])
    assert main(["report", str(tmp_path / "runs"), "--out", str(tmp_path / "out")]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "no Table 1 experiments" in err, err
    assert not (tmp_path / "out").exists()


def test_claims_are_judged_by_one_sided_welch_tests():
    """'beats' needs a significant a > b; 'matches or beats' fails only on a significant a < b; too few seeds
    are said, not judged; diverged seeds are left out."""
    from scipy import stats

    from hyperjax import claims

    beats, matches = claims.Claim("1", "bias", ">", "kaiming", 1), claims.Claim("2", "bias", ">=", "hfi", 1)
    a, b = np.array([36.0, 36.5, 37.0, 36.2]), np.array([30.0, 33.0, 29.0, 31.5])
    v = claims.judge(beats, "grid", a, b)
    assert v.held and v.p == stats.ttest_ind(a, b, equal_var=False, alternative="greater").pvalue < 0.05
    assert not claims.judge(beats, "grid", a, a + 0.1).held  # a tie does not beat
    assert claims.judge(matches, "grid", a, a + 0.1).held  # but it matches
    v = claims.judge(matches, "grid", b, a)
    assert not v.held and v.p == stats.ttest_ind(b, a, equal_var=False, alternative="less").pvalue
    v = claims.judge(beats, "grid", np.append(a, np.nan), b)
    assert v.a[2] == 4 and v.held  # the diverged seed is left out
    assert claims.judge(beats, "grid", a[:1], b).held is None


def test_report_writes_the_papers_claims_with_p_values(tmp_path):
    fake_run(tmp_path / "runs", "grid_bias", [36.9, 36.7, 36.8])
    fake_run(tmp_path / "runs", "grid_kaiming", [30.0, 31.0, 29.5])
    fake_run(tmp_path / "runs", "grid_hfi", [37.5, 37.6, 37.4])
    report(tmp_path / "runs", tmp_path / "out")
    md = (tmp_path / "out" / "claims.md").read_text()
    assert "| 1 | (1) HN Bias-HyperInit beats HN Kaiming | Grid-World | 36.8 ± 0.058 (3) | 30.17 ± 0.44 (3) |" in md
    assert md.count("| yes |") == 1 and md.count("| **no** |") == 1  # Bias is under HFI: claim (2) fails
    assert "Standard" not in md.split("\n\n")[1]  # no claim on a method that did not run


def test_the_size_studys_claim_is_judged_at_each_base_size(tmp_path):
    from hyperjax import experiments

    for name, per_seed in (("size_cheetah_dir_standard_XS", [900.0, 950.0, 920.0]),
                           ("size_cheetah_dir_bias_XS", [1500.0, 1480.0, 1530.0]),
                           ("size_cheetah_dir_standard_M", [2000.0, 2050.0, 2010.0]),
                           ("size_cheetah_dir_bias_M", [1200.0, 1250.0, 1190.0]),
                           ("size_cheetah_dir_bias_XL", [2300.0, 2250.0, 2350.0]),
                           ("size_cheetah_dir_standard_XXL", [2400.0, 2500.0, 2450.0])):
        fake_run(tmp_path / "runs", name, per_seed, experiments.get(name).to_dict())
    report(tmp_path / "runs", tmp_path / "out")
    lines = (tmp_path / "out" / "claims.md").read_text().splitlines()
    rows = [line for line in lines if line.startswith("| 3 |")]
    assert len(rows) == 2  # equal base size: only XS and M have both architectures
    assert "Cheetah-Dir, base M" in rows[0] and rows[0].endswith("| **no** |")
    assert "Cheetah-Dir, base XS" in rows[1] and rows[1].endswith("| yes |")
    # equal total parameters: the XL hypernetwork against the XXL standard policy (2300 vs 2450: a < b, p = 0.011)
    (equal,) = [line for line in lines if line.startswith("| 4 |")]
    assert equal.startswith("| 4 | (2) HN Bias-HyperInit matches or beats Standard | Cheetah-Dir, HN at XL against "
                            "Standard at XXL | 2300 ± 29 (3) | 2450 ± 29 (3) |")
    assert equal.endswith("| **no** |")


def test_ml10_runs_make_table2s_ml10_column_and_its_claims(tmp_path):
    """ML10's VariBAD and RL2 rows beside the paper's values; its two claims (hypernetworks about twice the
    standard policy's test success under VariBAD, Bias-HyperInit about twice under RL2) judged."""
    for name, success in (("ml10_standard", [0.10, 0.12, 0.08]), ("ml10_hfi", [0.30, 0.26, 0.29]),
                          ("ml10_rl2_standard", [0.07, 0.06, 0.09]), ("ml10_rl2_bias", [0.08, 0.07, 0.06])):
        per_class = {"success_per_class": {"door-close-v3": [0.5, 0.1], "lever-pull-v3": [0.0, 0.0]}} \
            if name == "ml10_hfi" else {}
        fake_run(tmp_path / "runs", name, [1.0, 2.0, 3.0], success=success, summary=per_class)
    report(tmp_path / "runs", tmp_path / "out")
    table = (tmp_path / "out" / "table2.md").read_text()
    assert "| method | ML10 (ours) | ML10 (paper) |" in table
    # the per-class table has the rows whose summaries have classes
    assert "## ML10 success % per class: held-out test classes" in table and "training classes" not in table
    assert "| method | door-close-v3 | lever-pull-v3 |\n|---|---|---|\n| HN HFI | 50.0 ± 10.0 | 0.0 ± 0.0 |\n" in table
    assert "| HN HFI | **28.3 ± 1.2** | 28.4 ± 6.0 |" in table
    assert "| RL2 HN Bias-HyperInit | 7.0 ± 0.6 | 14.2 ± 7.2 |" in table
    claims = (tmp_path / "out" / "claims.md").read_text()
    assert "| 2 | (4) HN HFI beats Standard | ML10 |" in claims
    rl2 = next(line for line in claims.splitlines() if "(5) RL2 HN Bias-HyperInit beats RL2 Standard" in line)
    assert rl2.endswith("| **no** |")  # 7.0 vs 7.3: not twice


def test_table2_takes_each_rows_rate_with_the_best_training_task_success(tmp_path):
    """Of a row's learning rates, across run directories and inside a `--lrs` sweep, Table 2 shows the one with
    the best success on the training tasks (the paper's choice), naming it, even where another rate did better
    on the test tasks; its claims use that rate's seeds."""
    def sweep(folder, lrs, test, train):
        d = tmp_path / "runs" / folder
        d.mkdir(parents=True)
        labels = [f"lr{lr:g}_seed_{s}" if len(lrs) > 1 else f"seed_{s}" for lr in lrs for s in range(2)]
        lines = ["chunk,frames,return_mean,return_se," + ",".join(f"return_{x}" for x in labels)]
        lines += [f"{c},{f},0,0," + ",".join("1.0" for _ in labels) for c, f in enumerate((1000, 2000))]
        (d / "metrics.csv").write_text("\n".join(lines) + "\n")
        (d / "config.json").write_text(json.dumps({"experiment": "ml10_hfi", "lr": lrs[0]}))
        (d / "summary.json").write_text(json.dumps({
            "experiment": "ml10_hfi", "frames": 2000, "lrs": lrs, "metric_window": 0.1,
            "return_per_member": dict.fromkeys(labels, 1.0),
            "success_per_member": dict(zip(labels, test, strict=True)),
            "train_tasks_success_per_member": dict(zip(labels, train, strict=True))}))

    sweep("ml10_hfi_sweep", [1e-3, 3e-4], test=[0.50, 0.52, 0.20, 0.22], train=[0.30, 0.32, 0.60, 0.62])
    sweep("ml10_hfi_1e-4", [1e-4], test=[0.25, 0.27], train=[0.40, 0.42])
    fake_run(tmp_path / "runs", "ml10_standard", [1.0, 2.0], success=[0.10, 0.12])
    report(tmp_path / "runs", tmp_path / "out")
    table = (tmp_path / "out" / "table2.md").read_text()
    assert "| HN HFI | **21.0 ± 1.0** (lr 0.0003) | 28.4 ± 6.0 |" in table
    assert "| Standard | 11.0 ± 1.0 | 10.2 ± 3.0 |" in table  # one rate: no bracket
    assert "ML10 10%" in table
    claims = (tmp_path / "out" / "claims.md").read_text()
    assert "| 2 | (4) HN HFI beats Standard | ML10 |" in claims
