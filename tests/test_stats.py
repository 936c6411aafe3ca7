"""drake_bpo.study.stats against scipy and against hand computations."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest
from scipy import stats as sps

from drake_bpo.study import stats


# ---- bootstrap --------------------------------------------------------------------------------------------
def test_bootstrap_ci_matches_scipy_percentile():
    x = np.random.default_rng(7).gamma(2.0, 3.0, size=120)  # skewed, cycle-time-like [s]
    est, low, high = stats.bootstrap_ci(x, n_resamples=8000, rng=1)
    ref = sps.bootstrap((x,), np.mean, method="percentile", n_resamples=8000, confidence_level=0.95,
                        rng=np.random.default_rng(2)).confidence_interval
    assert est == pytest.approx(x.mean())
    width = ref.high - ref.low
    assert low < est < high
    assert abs(low - ref.low) < 0.08 * width
    assert abs(high - ref.high) < 0.08 * width


def test_bootstrap_ci_statistic_without_axis_and_confidence():
    x = np.random.default_rng(3).normal(5.0, 2.0, size=80)
    med = stats.bootstrap_ci(x, statistic=lambda v: float(np.median(v)), n_resamples=4000, rng=0)
    ref = sps.bootstrap((x,), np.median, method="percentile", n_resamples=4000,
                        rng=np.random.default_rng(9)).confidence_interval
    assert med[0] == pytest.approx(np.median(x))
    assert abs(med[1] - ref.low) < 0.15 * (ref.high - ref.low)
    assert abs(med[2] - ref.high) < 0.15 * (ref.high - ref.low)
    e50 = stats.bootstrap_ci(x, confidence=0.5, rng=0)
    e95 = stats.bootstrap_ci(x, confidence=0.95, rng=0)
    assert e95[1] < e50[1] < e50[2] < e95[2]


def test_bootstrap_ci_degenerate_inputs():
    assert all(np.isnan(v) for v in stats.bootstrap_ci([], rng=0))
    assert all(np.isnan(v) for v in stats.bootstrap_ci([np.nan, np.nan], rng=0))
    assert stats.bootstrap_ci([4.0], rng=0) == (4.0, 4.0, 4.0)
    assert stats.bootstrap_ci([1.0, np.nan, 3.0], rng=0)[0] == pytest.approx(2.0)


def test_bootstrap_ci_covers_the_true_mean_for_most_seeds():
    mu, hits, trials = 3.0, 0, 100
    for s in range(trials):
        x = np.random.default_rng(1000 + s).normal(mu, 1.0, size=50)
        _, lo, hi = stats.bootstrap_ci(x, n_resamples=1000, rng=s)
        hits += lo <= mu <= hi
    assert hits >= 85  # nominal 95%; the percentile bootstrap undercovers a little at n = 50
    assert hits < trials  # and it is an interval, not the whole line


def test_bootstrap_weights_rows_and_hierarchical():
    w = stats.bootstrap_weights(7, n_resamples=300, rng=0)
    assert w.shape == (300, 7) and (w.sum(axis=1) == 7).all() and (w >= 0).all()
    groups = ["a"] * 3 + ["b"] * 2 + ["c"] * 4
    wh = stats.bootstrap_weights(9, groups=groups, n_resamples=300, method="hierarchical", rng=0)
    assert wh.shape == (300, 9)
    # each task drawn k times contributes k × (its number of seeds) rows, and there are 3 task draws
    per_group = np.stack([wh[:, :3].sum(1) / 3, wh[:, 3:5].sum(1) / 2, wh[:, 5:].sum(1) / 4], axis=1)
    assert np.allclose(per_group, np.round(per_group))
    assert (per_group.sum(axis=1) == 3).all()
    with pytest.raises(ValueError):
        stats.bootstrap_weights(3, n_resamples=2, method="hierarchical", rng=0)


def _task_seed_frame(n_tasks=10, n_seeds=5, between=5.0, within=0.2, seed=0) -> pd.DataFrame:
    rng = np.random.default_rng(seed)
    task_means = rng.normal(12.0, between, n_tasks)
    return pd.DataFrame([{"task_id": f"t{t}", "seed": s, "best_cost": task_means[t] + rng.normal(0, within),
                          "success": (t + s) % 3 != 0}
                         for t in range(n_tasks) for s in range(1, n_seeds + 1)])


def test_bootstrap_ci_tasks_seeds_rows_and_hierarchical():
    df = _task_seed_frame()
    est, lo, hi = stats.bootstrap_ci_tasks_seeds(df, "best_cost", "task_id", "seed", n_resamples=4000, rng=0)
    assert est == pytest.approx(df.best_cost.mean())
    ref = sps.bootstrap((df.best_cost.to_numpy(),), np.mean, method="percentile", n_resamples=4000,
                        rng=np.random.default_rng(5)).confidence_interval
    assert abs(lo - ref.low) < 0.1 * (ref.high - ref.low) and abs(hi - ref.high) < 0.1 * (ref.high - ref.low)
    # tasks differ far more than seeds: resampling tasks gives a wider interval (~ sqrt(n_seeds) wider)
    e2, lo2, hi2 = stats.bootstrap_ci_tasks_seeds(df, "best_cost", "task_id", "seed", n_resamples=4000,
                                                  method="hierarchical", rng=0)
    assert e2 == pytest.approx(est)
    assert (hi2 - lo2) > 1.5 * (hi - lo)
    # the order of the rows does not matter
    shuffled = df.sample(frac=1.0, random_state=3)
    assert stats.bootstrap_ci_tasks_seeds(shuffled, "best_cost", "task_id", "seed", n_resamples=500, rng=4) == \
        stats.bootstrap_ci_tasks_seeds(df, "best_cost", "task_id", "seed", n_resamples=500, rng=4)
    # where=: the mean over successful rows, resampling all rows
    es, los, his = stats.bootstrap_ci_tasks_seeds(df, "best_cost", where="success", n_resamples=2000, rng=0)
    assert es == pytest.approx(df.loc[df.success, "best_cost"].mean())
    assert los <= es <= his


def test_run_summary():
    df = _task_seed_frame(n_tasks=6, n_seeds=3)
    s = stats.run_summary(df, n_resamples=2000, rng=0)
    assert s["n_runs"] == 18 and s["n_tasks"] == 6 and s["n_success"] == int(df.success.sum())
    assert s["mean_cost_s"] == pytest.approx(df.loc[df.success, "best_cost"].mean())
    assert s["success_rate"] == pytest.approx(df.success.mean())
    assert s["cost_low_s"] <= s["mean_cost_s"] <= s["cost_high_s"]
    assert 0.0 <= s["success_low"] <= s["success_rate"] <= s["success_high"] <= 1.0
    none = stats.run_summary(df.assign(success=False), n_resamples=200, rng=0)
    assert np.isnan(none["mean_cost_s"]) and np.isnan(none["cost_low_s"])
    assert none["success_rate"] == 0.0 and none["success_high"] == 0.0


# ---- Wilcoxon ---------------------------------------------------------------------------------------------
def _wilcoxon_frame() -> pd.DataFrame:
    rng = np.random.default_rng(11)
    base = rng.uniform(8, 16, 12)
    offset = {"random": 1.0, "ga": 0.0, "sgd": 0.3, "dummy": 0.0}
    rows = []
    for opt, off in offset.items():
        for t in range(12):
            for seed in (1, 2, 3):
                noise = 0.0 if opt == "dummy" else rng.normal(0, 0.5)
                rows.append({"task_id": f"t{t:02d}", "seed": seed, "optimizer": opt,
                             "best_cost": base[t] + off + noise})
    return pd.DataFrame(rows)


def test_wilcoxon_pairs_match_scipy_on_per_task_means():
    df = _wilcoxon_frame()
    w = stats.wilcoxon_pairs(df, "best_cost", "task_id", "optimizer")
    assert len(w) == 6  # 4 optimizers → 6 pairs
    assert list(w[["a", "b"]].itertuples(index=False, name=None))[0] == ("dummy", "random")
    per_task = df.groupby(["optimizer", "task_id"]).best_cost.mean().unstack("optimizer")
    for r in w.itertuples():
        ref = sps.wilcoxon(per_task[r.a], per_task[r.b])
        assert r.p_value == pytest.approx(ref.pvalue, rel=1e-12)
        assert r.statistic == pytest.approx(ref.statistic)
        assert r.p_bonferroni == pytest.approx(min(1.0, 6 * ref.pvalue))
        assert r.significant == (min(1.0, 6 * ref.pvalue) < 0.05)
        assert r.median_diff == pytest.approx(np.median(per_task[r.a] - per_task[r.b]))
        assert r.n_tasks == 12
    ga_random = w[(w.a == "random") & (w.b == "ga")].iloc[0]
    assert ga_random.better == "ga" and ga_random.significant  # 1 s better on every task


def test_wilcoxon_pairs_all_zero_differences_and_missing_pairs():
    df = pd.DataFrame({"task_id": ["a", "b", "c", "a", "b", "c", "d"], "optimizer": ["x"] * 3 + ["y"] * 3 + ["z"],
                       "best_cost": [1.0, 2.0, 3.0, 1.0, 2.0, 3.0, 5.0]})
    w = stats.wilcoxon_pairs(df, "best_cost", "task_id", "optimizer").set_index(["a", "b"])
    xy = w.loc[("x", "y")]
    assert xy.p_value == 1.0 and xy.p_bonferroni == 1.0 and not xy.significant
    assert "zero" in xy.note and xy.better == ""
    xz = w.loc[("x", "z")]
    assert xz.n_tasks == 0 and xz.p_value == 1.0 and xz.note


def test_bonferroni_multiplies_and_caps():
    assert np.allclose(stats.bonferroni([0.01, 0.2, 0.5]), [0.03, 0.6, 1.0])
    assert np.allclose(stats.bonferroni([0.01], n_tests=10), [0.1])
    assert np.allclose(stats.bonferroni([0.3, 0.04], n_tests=5), [1.0, 0.2])


# ---- highlight --------------------------------------------------------------------------------------------
def test_highlight_row():
    est = {"dummy": 15.7, "random": 10.8, "ga": 9.0, "bo": 11.4, "sgd": float("nan")}
    ci = {"dummy": (15.0, 16.5), "random": (10.2, 11.5), "ga": (8.7, 9.6), "bo": (10.5, 12.0),
          "sgd": (float("nan"), float("nan"))}
    # literal definition: outside all other CIs, on either side
    assert stats.highlight(est, ci) == {"dummy", "ga"}
    assert stats.highlight(est, ci, better="lower") == {"ga"}
    assert stats.highlight(est, ci, better="higher") == {"dummy"}
    # ga's mean inside random's CI: no longer highlighted
    ci2 = {**ci, "random": (8.9, 11.5)}
    assert stats.highlight(est, ci2, better="lower") == set()
    # on the boundary is not outside
    assert stats.highlight({"a": 1.0, "b": 2.0}, {"a": (0.5, 2.0), "b": (1.0, 3.0)}) == set()
    # nothing to compare against
    assert stats.highlight({"a": 1.0}, {"a": (0.0, 2.0)}) == set()


# ---- curves -------------------------------------------------------------------------------------------------
def _two_runs() -> tuple[pd.DataFrame, pd.DataFrame]:
    runs = pd.DataFrame({"run_id": ["A", "B"], "task_id": ["t1", "t2"], "failure_cost": [20.0, 20.0]})
    evals = pd.DataFrame({
        "run_id": ["A", "A", "A", "A", "B"],
        "cpu_time": [1.0, 2.0, 4.0, 5.0, 3.0],
        "cost": [20.0, 15.0, 12.0, 20.0, 10.0],
        "success": [False, True, True, False, True]})
    return runs, evals


TIMES = [0.0, 1.0, 2.5, 3.0, 4.5, 10.0]


def test_curve_matrices_by_hand():
    runs, evals = _two_runs()
    best, best_s, solved = stats.curve_matrices(evals, runs, TIMES)
    assert np.array_equal(best, [[20, 20, 15, 15, 12, 12], [20, 20, 20, 10, 10, 10]])
    nan = np.nan
    assert np.allclose(best_s, [[nan, nan, 15, 15, 12, 12], [nan, nan, nan, 10, 10, 10]], equal_nan=True)
    assert np.array_equal(solved, [[0, 0, 1, 1, 1, 1], [0, 0, 0, 1, 1, 1]])
    # a run without evaluations keeps its failure cost; rows in the order of runs
    runs3 = pd.concat([runs, pd.DataFrame({"run_id": ["C"], "task_id": ["t3"], "failure_cost": [50.0]})])
    best3, _, solved3 = stats.curve_matrices(evals.iloc[::-1], runs3, TIMES)
    assert np.array_equal(best3[2], [50] * 6) and not solved3[2].any()
    assert np.array_equal(best3[:2], best)


def test_best_cost_and_success_curves_by_hand():
    runs, evals = _two_runs()
    c = stats.best_cost_curve(evals, runs, TIMES, n_resamples=500, rng=0)
    assert np.allclose(c["mean"], [20, 20, 17.5, 12.5, 11, 11])
    assert list(c["time_s"]) == TIMES
    assert (c["low"] <= c["mean"] + 1e-12).all() and (c["mean"] <= c["high"] + 1e-12).all()
    # the band spans the two runs' values where they differ, and collapses where they agree
    assert c["low"][3] == pytest.approx(10.0) and c["high"][3] == pytest.approx(15.0)
    assert c["low"][0] == c["high"][0] == 20.0
    cs = stats.best_cost_curve(evals, runs, TIMES, mode="successful", n_resamples=500, rng=0)
    assert np.allclose(cs["mean"], [np.nan, np.nan, 15, 12.5, 11, 11], equal_nan=True)
    assert list(cs["n"]) == [0, 0, 1, 2, 2, 2]
    s = stats.success_curve(evals, runs, TIMES, n_resamples=500, rng=0)
    assert np.allclose(s["mean"], [0, 0, 0.5, 1, 1, 1])
    assert s["low"][2] == 0.0 and s["high"][2] == 1.0
    with pytest.raises(ValueError):
        stats.best_cost_curve(evals, runs, TIMES, mode="median")
