"""drake_bpo.study.report on a synthetic results folder in the runner's file format."""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from scipy import stats as sps

from drake_bpo.errors import InputError
from drake_bpo.cli.report import report_cli
from drake_bpo.study import report
from tests.conftest import BPO24

PAPER = BPO24 / "paper_results"
needs_paper = pytest.mark.skipif(not (PAPER / "final_1200s_summary.csv").is_file(),
                                 reason="../shared/bpo24/paper_results is not next to the project")

SETS = {"simple": 20.0, "hard": 50.0}       # set → failure cost [s]
SPACES = ["xyz", "xyz_rotvec"]
OPTS = {"random": 3.0, "ga": 0.0, "sgd": 1.5}  # optimizer → cost offset [s] (ga clearly best)
TASKS = [0, 1, 2]
SEEDS = [1, 2]
BUDGET = 10.0  # s of CPU time per run


def _write_run(root: Path, rec: dict, trace: pd.DataFrame | None) -> None:
    d = root / "runs" / rec["run_id"]
    d.mkdir(parents=True)
    (d / "result.json").write_text(json.dumps(rec))
    if trace is not None:
        trace.to_csv(d / "trace.csv", index=False)


def make_results(root: Path, opts: dict[str, float] = OPTS) -> Path:
    """72 ok runs (2 sets × 2 spaces × 3 optimizers (``opts``: name → cost offset [s]) × 3 tasks × 2 seeds)
    and one crashed run. Random fails on seed 2 of the hard set; costs: task base + optimizer offset +
    small noise, improving over CPU time."""
    rng = np.random.default_rng(42)
    index = []
    for set_, fail in SETS.items():
        for space in SPACES:
            for opt, off in opts.items():
                for t in TASKS:
                    for seed in SEEDS:
                        run_id = f"{set_}-{t}-{opt}-{space}-{seed}"
                        succeeds = not (opt == "random" and set_ == "hard" and seed == 2)
                        n = 15
                        cpu = np.sort(rng.uniform(0.05, BUDGET * 0.95, n))
                        base = 9.0 + t + off + (2.0 if set_ == "hard" else 0.0)
                        first = int(rng.integers(0, 5))  # evaluations before the first success
                        ok = np.zeros(n, bool)
                        if succeeds:
                            ok[first:] = rng.uniform(size=n - first) < 0.6
                            ok[first] = True
                        # successful costs decrease over time towards base
                        cost = np.where(ok, base + 3.0 * np.exp(-cpu) + rng.uniform(0, 0.3, n), fail)
                        best = np.minimum.accumulate(cost)
                        trace = pd.DataFrame({
                            "eval": np.arange(n), "cpu_time": cpu, "wall_time": cpu * 1.1, "cost": cost,
                            "success": ok, "stage": np.where(ok, "done", "ik"), "reason": np.where(ok, "", "no IK"),
                            "params": [" ".join(f"{v:.6g}" for v in rng.uniform(-1, 1, 3)) for _ in range(n)],
                            "best_cost": best})
                        rec = {"run_id": run_id, "task_id": f"3g_3o/{t}",
                               "task_file": f"/data/{'3g_3o' if set_ == 'simple' else '5g_5o'}/{t}.json",
                               "task_set": set_, "optimizer": opt, "space": space, "seed": seed, "budget_s": BUDGET,
                               "failure_cost": fail, "status": "ok", "error": None, "success": bool(ok.any()),
                               "best_cost": float(best[-1]),
                               "first_success_cpu_s": float(cpu[ok][0]) if ok.any() else None,
                               "n_evals": n, "cpu_s": BUDGET, "valid": bool(ok.any())}
                        _write_run(root, rec, trace)
                        index.append(rec)
    crashed = {"run_id": "simple-0-ga-xyz-3", "task_id": "3g_3o/0", "task_file": "/data/tasks/3g_3o/0.json",
               "task_set": "simple", "optimizer": "ga", "space": "xyz", "seed": 3, "budget_s": BUDGET,
               "failure_cost": 20.0, "status": "crashed", "error": "worker died (signal 9)", "success": False,
               "best_cost": 20.0, "first_success_cpu_s": None, "n_evals": 0, "cpu_s": 0.0, "valid": False}
    _write_run(root, crashed, None)
    pd.DataFrame(index + [crashed]).to_csv(root / "index.csv", index=False)
    return root


@pytest.fixture(scope="module")
def results(tmp_path_factory) -> Path:
    return make_results(tmp_path_factory.mktemp("results"))


@pytest.fixture(scope="module")
def written(results, tmp_path_factory) -> dict[str, Path]:
    paper = PAPER if PAPER.is_dir() else None
    return report.write_report(results, tmp_path_factory.mktemp("report"), paper_dir=paper, n_boot=500, seed=0)


def _ok_runs(results: Path) -> pd.DataFrame:
    recs = [json.loads(p.read_text()) for p in sorted((results / "runs").glob("*/result.json"))]
    df = pd.DataFrame(recs)
    return df[df.status == "ok"]


def test_read_results(results):
    runs, evals = report.read_results(results)
    assert len(runs) == 73 and (runs.status == "ok").sum() == 72
    assert set(report.RUN_FIELDS) <= set(runs.columns)
    assert len(evals) == 72 * 15 and set(evals.run_id) == set(runs.run_id[runs.status == "ok"])
    assert evals.success.dtype == bool


def test_every_file_is_written(written):
    names = {"report.md", "table1.csv", "table1.md", "wilcoxon.csv", "runs.csv", "curves.csv"}
    names |= {f"fig3_{s}_{sp}.png" for s in SETS for sp in SPACES}
    if PAPER.is_dir():
        names.add("paper_comparison.csv")
    assert names <= set(written)
    for p in written.values():
        assert p.is_file() and p.stat().st_size > 0


def test_table1_matches_pandas(written, results):
    t1 = pd.read_csv(written["table1.csv"])
    assert len(t1) == len(SETS) * len(SPACES) * len(OPTS)
    ok = _ok_runs(results)
    g = ok.groupby(["task_set", "space", "optimizer"])
    ref = pd.DataFrame({"n_runs": g.size(), "success_rate": g.success.mean(),
                        "mean_cost_s": ok[ok.success].groupby(["task_set", "space", "optimizer"]).best_cost.mean()})
    for r in t1.itertuples():
        e = ref.loc[(r.set, r.space, r.optimizer)]
        assert r.n_runs == e.n_runs == len(TASKS) * len(SEEDS)  # the crashed run is not counted
        assert r.success_rate == pytest.approx(e.success_rate)
        assert r.mean_cost_s == pytest.approx(e.mean_cost_s)
        assert r.cost_low_s <= r.mean_cost_s <= r.cost_high_s
        assert r.success_low <= r.success_rate <= r.success_high
        assert r.budget_s == BUDGET
    hard_random = t1[(t1.set == "hard") & (t1.optimizer == "random")]
    assert (hard_random.success_rate == 0.5).all()
    # ga is 1.5 s better than sgd and 3 s better than random on every task: highlighted in every row
    assert set(t1.loc[t1.cost_highlight, "optimizer"]) == {"ga"}
    assert t1.cost_highlight.sum() == len(SETS) * len(SPACES)
    md = written["table1.md"].read_text()
    ga = t1[(t1.set == "simple") & (t1.space == "xyz") & (t1.optimizer == "ga")].iloc[0]
    assert f"**{ga.mean_cost_s:.2f}**" in md
    assert "random | ga | sgd" in md


def test_wilcoxon_csv(written, results):
    w = pd.read_csv(written["wilcoxon.csv"])
    assert len(w) == len(SETS) * len(SPACES) * 3  # 3 pairs of 3 optimizers
    ok = _ok_runs(results)
    cell = ok[(ok.task_set == "simple") & (ok.space == "xyz_rotvec")]
    per_task = cell.groupby(["optimizer", "task_id"]).best_cost.mean().unstack("optimizer")
    for r in w[(w.set == "simple") & (w.space == "xyz_rotvec")].itertuples():
        p = sps.wilcoxon(per_task[r.a], per_task[r.b]).pvalue
        assert r.p_value == pytest.approx(p)
        assert r.p_bonferroni == pytest.approx(min(1.0, 3 * p))
        assert r.n_tasks == len(TASKS)
    rg = w[(w.a == "random") & (w.b == "ga")]
    assert (rg.better == "ga").all()
    assert "Wilcoxon" in written["report.md"].read_text()


def test_wilcoxon_paired_by_task_and_seed(results):
    ok = _ok_runs(results)
    cell = ok[(ok.task_set == "simple") & (ok.space == "xyz_rotvec")]
    w = report.wilcoxon_table(cell, pair_by="task-seed")
    per_run = cell.pivot_table(index=["task_id", "seed"], columns="optimizer", values="best_cost")
    assert len(w) == 3
    for r in w.itertuples():
        assert r.n_tasks == len(TASKS) * len(SEEDS)  # one pair per task and seed
        assert r.p_value == pytest.approx(sps.wilcoxon(per_run[r.a], per_run[r.b]).pvalue)
    with pytest.raises(ValueError, match="pair_by"):
        report.wilcoxon_table(cell, pair_by="seed")


def test_figures_are_real_images(written):
    import matplotlib.image as mpimg

    for s in SETS:
        for sp in SPACES:
            img = mpimg.imread(written[f"fig3_{s}_{sp}.png"])
            assert img.ndim == 3 and img.shape[0] > 200 and img.shape[1] > 400
            assert float(img[..., :3].std()) > 0.01  # not uniform


def test_curves_end_at_table1(written):
    cv = pd.read_csv(written["curves.csv"])
    t1 = pd.read_csv(written["table1.csv"])
    last = cv[cv.time_s == cv.time_s.max()]
    m = last.merge(t1, on=["set", "space", "optimizer"])
    assert len(m) == len(t1)
    assert np.allclose(m.success_mean, m.success_rate)
    assert np.allclose(m.cost_mean_s, m.mean_cost_s)  # every run ends at its final best
    first = cv[cv.time_s == 0.0]
    assert (first.success_mean == 0).all() and first.cost_mean_s.isna().all()
    # the all-runs curve starts at the failure cost of the set
    assert np.allclose(first.cost_all_mean_s, first.set.map(SETS))
    # best-so-far curves never go up
    for _, g in cv.groupby(["set", "space", "optimizer"]):
        assert (np.diff(g.cost_all_mean_s.to_numpy()) <= 1e-9).all()
        assert (np.diff(g.success_mean.to_numpy()) >= -1e-9).all()


def test_report_md_lists_runs_statuses_budget_and_excluded(written):
    md = written["report.md"].read_text()
    assert "73 runs" in md and "72 with status `ok`" in md
    assert "crashed: 1" in md and "simple-0-ga-xyz-3" in md and "worker died" in md
    assert "bootstrap" in md and "500" in md
    assert "| simple | xyz | random, ga, sgd | 3 | 2 | 18 | 10 | 20 |" in md
    assert "fig3_hard_xyz_rotvec.png" in md
    runs = pd.read_csv(written["runs.csv"])
    assert len(runs) == 73 and runs.included.sum() == 72
    assert not runs.set_index("run_id").loc["simple-0-ga-xyz-3", "included"]


@needs_paper
def test_paper_comparison(written):
    pc = pd.read_csv(written["paper_comparison.csv"])
    assert set(pc.set) == {"simple", "hard"} and set(pc.paper_set) == {"test_simple", "test_hard"}
    assert set(pc.paper_alg) == {"Random", "GA", "SGD"}
    summary = pd.read_csv(PAPER / "final_1200s_summary.csv")
    for r in pc.itertuples():
        s = summary[(summary.action_space == r.space) & (summary.set == r.paper_set) & (summary.alg == r.paper_alg)]
        assert r.paper_mean_cost_s == pytest.approx(s.mean_cost_s.iloc[0])
        assert r.paper_success_rate == pytest.approx(s.mean_success_rate.iloc[0])
        assert r.budget_s == BUDGET and r.paper_budget_s == 1200
        assert np.isnan(r.paper_cost_at_budget_s)  # the study's curves start at 0.5 min > our 10 s
    md = written["report.md"].read_text()
    assert "test_simple" in md and "tuning" in md and "1200 s" in md


@needs_paper
def test_paper_curves_long_form():
    summary, curves = report.read_paper(PAPER)
    assert summary is not None and curves is not None
    assert curves.time_s.max() == pytest.approx(20.5 * 60)
    assert (curves.low_cost.dropna() <= curves.high_cost.dropna()).all()
    end = curves[(curves.time_s == 1230.0) & (curves.space == "xyz") & (curves.set == "test_edge_hard")
                 & (curves.alg == "BO")].iloc[0]
    s = summary[(summary.action_space == "xyz") & (summary.set == "test_edge_hard") & (summary.alg == "BO")].iloc[0]
    assert end.mean_cost == pytest.approx(s.mean_cost_s)


def test_no_paper_dir_and_bad_inputs(results, tmp_path):
    w = report.write_report(results, tmp_path / "r", paper_dir=None, n_boot=100)
    assert "paper_comparison.csv" not in w
    assert "No paper_results folder" in w["report.md"].read_text()
    with pytest.raises(InputError, match="does-not-exist"):
        report.write_report(tmp_path / "does-not-exist", tmp_path / "r2")
    (tmp_path / "empty").mkdir()
    with pytest.raises(InputError, match="empty"):
        report.write_report(tmp_path / "empty", tmp_path / "r3")
    with pytest.raises(InputError, match="no-paper"):
        report.write_report(results, tmp_path / "r4", paper_dir=tmp_path / "no-paper")


def test_unreadable_record_is_listed_not_fatal(tmp_path):
    root = make_results(tmp_path / "res")
    bad = root / "runs" / "broken"
    bad.mkdir()
    (bad / "result.json").write_text("{ not json")
    runs, _ = report.read_results(root)
    assert runs.set_index("run_id").loc["broken", "status"] == "unreadable"
    w = report.write_report(root, tmp_path / "out", n_boot=100)
    assert "broken" in w["report.md"].read_text()


def test_tpe_and_cmaes_appear_beside_the_studys_optimizers(tmp_path):
    # the study published no numbers for them: their rows and curves are ours alone
    root = make_results(tmp_path / "res", {"cmaes": 0.5, "random": 3.0, "tpe": 1.0, "ga": 0.0})
    w = report.write_report(root, tmp_path / "r", paper_dir=PAPER if PAPER.is_dir() else None, n_boot=100)
    t1 = pd.read_csv(w["table1.csv"])
    for (set_, space), cell in t1.groupby(["set", "space"], sort=False):
        assert list(cell.optimizer) == ["random", "ga", "tpe", "cmaes"], (set_, space)
    assert set(pd.read_csv(w["curves.csv"]).optimizer) == {"random", "ga", "tpe", "cmaes"}
    assert {"tpe", "cmaes"} <= set(pd.read_csv(w["wilcoxon.csv"]).a) | set(pd.read_csv(w["wilcoxon.csv"]).b)
    assert "| set | space | budget [s] | random | ga | tpe | cmaes |" in w["table1.md"].read_text()
    colors = report._colors(report.OPTIMIZER_ORDER)
    assert len({tuple(c) for c in colors.values()}) == len(report.OPTIMIZER_ORDER) == 7
    if PAPER.is_dir():
        pc = pd.read_csv(w["paper_comparison.csv"])
        assert set(pc.optimizer) == {"random", "ga"}


def test_report_cli_prints_paths_and_table(results, tmp_path, capsys):
    args = argparse.Namespace(results=results, out=tmp_path / "cli", paper=None, bootstrap=100, seed=1)
    assert report_cli(args) == 0
    out = capsys.readouterr().out
    assert str(tmp_path / "cli" / "report.md") in out
    assert "Mean best cycle time" in out and "| simple | xyz |" in out
    args = argparse.Namespace(results=tmp_path / "missing", out=tmp_path / "cli2", paper=None, bootstrap=100, seed=1)
    with pytest.raises(InputError, match="missing"):
        report_cli(args)
