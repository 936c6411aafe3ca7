"""Statistics of a benchmark: bootstrap confidence intervals, Wilcoxon signed-rank tests, highlighting and
curves over CPU time. numpy, scipy and pandas only (pandas for the tabular inputs); no Drake.

The study (Mayer & Althoff) reports "mean and 95% confidence interval by bootstrapping over all tasks and
seeds; Wilcoxon signed-rank tests with Bonferroni correction over all evaluation tasks between algorithms;
'highlighted' = mean outside all other CIs of the same row". The choices made here:

- **Bootstrap** (percentile method). By default the unit of resampling is the *run*: one row per
  (task, seed) pair, resampled jointly with replacement (``method="rows"``) — every run is an independent
  draw of "a task and a seed". ``method="hierarchical"`` resamples tasks with replacement and then the
  runs (seeds) of each drawn task with replacement: wider intervals when tasks differ more than seeds,
  which generalizes to new tasks rather than to new seeds of the same tasks.
- Resamples are drawn as **multinomial weights** (how often each row is drawn), so means of many
  columns (a curve over time) come from one matrix product. A resample whose statistic is undefined
  (e.g. a mean over successful runs when the resample holds no successful run) is dropped before the
  percentiles are taken.
- **Mean best cycle time** [s] is taken over *successful* runs only (NaN if there is none); its CI
  resamples all runs (so the number of successes varies between resamples, as it would in a repetition of
  the benchmark) and takes the mean over the successful runs of each resample.
- **Wilcoxon**: per optimizer, the value is first averaged over the seeds of each task (one paired value
  per task: the test is over tasks, as the study's "over all evaluation tasks"); only tasks that both
  optimizers ran are paired. Zero differences are dropped (``zero_method="wilcox"``, scipy's default).
  Bonferroni: p × number of pairs tested in the call (one call per set × space), capped at 1.
- **Highlight**: an entry is highlighted when its mean lies strictly outside every other entry's CI in
  the row; entries with an undefined mean are never highlighted and entries with an undefined CI are not
  compared against. With ``better="lower"`` / ``"higher"`` an entry must also lie on the good side of
  every other CI (the best, clearly).

Units: costs and times in s, rates in [0, 1].
"""

from __future__ import annotations

import warnings
from collections.abc import Callable, Hashable, Mapping, Sequence
from itertools import combinations
from typing import Literal

import numpy as np
import pandas as pd

# scipy.stats (~0.6 s to import) is imported inside the Wilcoxon test, the one function that needs it

Method = Literal["rows", "hierarchical"]

__all__ = [
    "bootstrap_ci", "bootstrap_weights", "weighted_mean_ci", "bootstrap_ci_tasks_seeds", "run_summary",
    "wilcoxon_pairs", "bonferroni", "highlight", "curve_matrices", "best_cost_curve", "success_curve",
]


def _rng(rng: np.random.Generator | int | None) -> np.random.Generator:
    return rng if isinstance(rng, np.random.Generator) else np.random.default_rng(rng)


def _percentiles(stats: np.ndarray, confidence: float) -> tuple[np.ndarray, np.ndarray]:
    """Percentile CI along axis 0, ignoring NaN resamples (NaN where every resample is NaN)."""
    alpha = 100.0 * (1.0 - confidence) / 2.0
    stats = np.asarray(stats, float)
    if stats.ndim == 1:
        stats = stats[:, None]
    low = np.full(stats.shape[1], np.nan)
    high = np.full(stats.shape[1], np.nan)
    ok = np.any(np.isfinite(stats), axis=0)
    if ok.any():
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", RuntimeWarning)
            low[ok], high[ok] = np.nanpercentile(stats[:, ok], [alpha, 100.0 - alpha], axis=0)
    return low, high


def bootstrap_ci(values: Sequence[float] | np.ndarray, *, statistic: Callable[..., float] = np.mean,
                 n_resamples: int = 2000, confidence: float = 0.95,
                 rng: np.random.Generator | int | None = None) -> tuple[float, float, float]:
    """Percentile bootstrap of ``statistic`` over ``values``: ``(estimate, low, high)``.

    NaN values are dropped first; with no value left the result is all NaN, with one value the interval
    is that value. ``statistic`` is called as ``statistic(sample, axis=-1)`` on a (n_resamples, n) array
    when it accepts ``axis`` (numpy reductions do), otherwise once per resample."""
    x = np.asarray(values, float).ravel()
    x = x[~np.isnan(x)]
    if x.size == 0:
        return (np.nan, np.nan, np.nan)
    est = float(statistic(x))
    if x.size == 1:
        return (est, est, est)
    gen = _rng(rng)
    idx = gen.integers(0, x.size, size=(n_resamples, x.size))
    try:
        stats = np.asarray(statistic(x[idx], axis=-1), float)
        if stats.shape != (n_resamples,):
            raise TypeError
    except TypeError:
        stats = np.array([statistic(x[i]) for i in idx], float)
    low, high = _percentiles(stats, confidence)
    return (est, float(low[0]), float(high[0]))


def bootstrap_weights(n_rows: int, *, groups: Sequence[Hashable] | np.ndarray | None = None,
                      n_resamples: int = 2000, method: Method = "rows",
                      rng: np.random.Generator | int | None = None) -> np.ndarray:
    """Bootstrap resamples as counts: an int array (n_resamples, n_rows), how often each row is drawn.

    ``method="rows"``: n_rows draws with replacement from all rows. ``method="hierarchical"`` (needs
    ``groups``, one label per row, e.g. the task): draw as many groups as there are, with replacement,
    then for each drawn group as many rows of that group as it has, with replacement (k draws of a group
    of m rows = one multinomial of k·m draws over its rows)."""
    gen = _rng(rng)
    if n_rows == 0:
        return np.zeros((n_resamples, 0), int)
    if method == "rows":
        return gen.multinomial(n_rows, np.full(n_rows, 1.0 / n_rows), size=n_resamples)
    if method != "hierarchical":
        raise ValueError(f"unknown bootstrap method {method!r} (rows | hierarchical)")
    if groups is None:
        raise ValueError("method='hierarchical' needs groups (one label per row)")
    labels = np.asarray(pd.factorize(pd.Series(list(groups)))[0])
    if labels.size != n_rows:
        raise ValueError(f"{labels.size} group labels for {n_rows} rows")
    n_groups = int(labels.max()) + 1
    group_draws = gen.multinomial(n_groups, np.full(n_groups, 1.0 / n_groups), size=n_resamples)
    w = np.zeros((n_resamples, n_rows), int)
    for g in range(n_groups):
        rows = np.flatnonzero(labels == g)
        m = rows.size
        w[:, rows] = gen.multinomial(group_draws[:, g] * m, np.full(m, 1.0 / m))
    return w


def weighted_mean_ci(values: np.ndarray, weights: np.ndarray, *, mask: np.ndarray | None = None,
                     confidence: float = 0.95) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Mean and percentile CI of ``values`` (n_rows,) or (n_rows, n_cols) under bootstrap ``weights``.

    With ``mask`` (same shape as values, bool) the mean is over the masked rows only (per column): NaN where
    no row is masked; resamples without a masked row are dropped. Returns arrays (estimate, low, high)
    with one entry per column."""
    x = np.asarray(values, float)
    one_d = x.ndim == 1
    if one_d:
        x = x[:, None]
    m = np.ones_like(x, bool) if mask is None else np.asarray(mask, bool).reshape(x.shape)
    m = m & ~np.isnan(x)
    xz = np.where(m, x, 0.0)
    mf = m.astype(float)
    with np.errstate(invalid="ignore", divide="ignore"):
        est = xz.sum(axis=0) / mf.sum(axis=0)
        w = np.asarray(weights, float)
        stats = (w @ xz) / (w @ mf)
    low, high = _percentiles(stats, confidence)
    est = np.where(mf.sum(axis=0) > 0, est, np.nan)
    return est, low, high


def bootstrap_ci_tasks_seeds(df: pd.DataFrame, value_col: str, task_col: str = "task_id",
                             seed_col: str = "seed", *, where: str | np.ndarray | None = None,
                             n_resamples: int = 2000, confidence: float = 0.95, method: Method = "rows",
                             rng: np.random.Generator | int | None = None) -> tuple[float, float, float]:
    """Mean of ``value_col`` with a bootstrap CI over the runs of ``df`` (one row per task × seed).

    ``method="rows"`` resamples the (task, seed) rows jointly; ``"hierarchical"`` resamples tasks, then
    seeds within tasks (see the module doc). ``where`` (a bool column name or array) restricts the mean to
    some rows — e.g. ``where="success"`` for the mean cost over successful runs — while the resampling
    is still over all rows. Rows are sorted by task and seed first, so the result does not depend on the
    order of ``df``. Returns ``(estimate, low, high)``."""
    if len(df) == 0:
        return (np.nan, np.nan, np.nan)
    mask = None
    if where is not None:
        mask = np.asarray(df[where] if isinstance(where, str) else where, bool)
    order = np.lexsort((df[seed_col].astype(str).to_numpy(), df[task_col].astype(str).to_numpy()))
    x = df[value_col].to_numpy(float)[order]
    mask = None if mask is None else mask[order]
    w = bootstrap_weights(len(df), groups=df[task_col].to_numpy()[order], n_resamples=n_resamples,
                          method=method, rng=rng)
    est, low, high = weighted_mean_ci(x, w, mask=mask, confidence=confidence)
    return (float(est[0]), float(low[0]), float(high[0]))


def run_summary(runs: pd.DataFrame, *, cost_col: str = "best_cost", success_col: str = "success",
                task_col: str = "task_id", seed_col: str = "seed", n_resamples: int = 2000,
                confidence: float = 0.95, method: Method = "rows",
                rng: np.random.Generator | int | None = None) -> dict[str, float]:
    """Table-1 numbers of one group of runs (one set × space × optimizer).

    Returns ``n_runs``, ``n_tasks``, ``n_success``; ``mean_cost_s``, ``cost_low_s``, ``cost_high_s``: the
    mean best cycle time [s] over the successful runs (NaN if none) and its CI; ``success_rate``,
    ``success_low``, ``success_high``: the share of successful runs and its CI. Both CIs come from the
    same resamples of the runs."""
    gen = _rng(rng)
    n = len(runs)
    out: dict[str, float] = {"n_runs": n, "n_tasks": int(runs[task_col].nunique()) if n else 0,
                             "n_success": int(runs[success_col].astype(bool).sum()) if n else 0}
    if n == 0:
        return {**out, **dict.fromkeys(["mean_cost_s", "cost_low_s", "cost_high_s", "success_rate",
                                        "success_low", "success_high"], np.nan)}
    order = np.lexsort((runs[seed_col].astype(str).to_numpy(), runs[task_col].astype(str).to_numpy()))
    cost = runs[cost_col].to_numpy(float)[order]
    succ = runs[success_col].astype(bool).to_numpy()[order]
    w = bootstrap_weights(n, groups=runs[task_col].to_numpy()[order], n_resamples=n_resamples,
                          method=method, rng=gen)
    c, cl, ch = weighted_mean_ci(cost, w, mask=succ, confidence=confidence)
    s, sl, sh = weighted_mean_ci(succ.astype(float), w, confidence=confidence)
    return {**out, "mean_cost_s": float(c[0]), "cost_low_s": float(cl[0]), "cost_high_s": float(ch[0]),
            "success_rate": float(s[0]), "success_low": float(sl[0]), "success_high": float(sh[0])}


# ---- Wilcoxon signed-rank tests --------------------------------------------------------------------------
def bonferroni(p_values: Sequence[float] | np.ndarray, n_tests: int | None = None) -> np.ndarray:
    """Bonferroni-corrected p-values: p × n_tests (default: how many p-values are given), capped at 1."""
    p = np.asarray(p_values, float)
    m = p.size if n_tests is None else int(n_tests)
    return np.minimum(p * m, 1.0)


#: the order of the optimizers in every table and figure (others follow, sorted by name)
OPTIMIZER_ORDER = ["dummy", "random", "ga", "bo", "sgd", "tpe", "cmaes"]


def _order_groups(groups: Sequence[Hashable]) -> list:
    gl = list(dict.fromkeys(groups))
    return [g for g in OPTIMIZER_ORDER if g in gl] + sorted((g for g in gl if g not in OPTIMIZER_ORDER), key=str)


def wilcoxon_pairs(df: pd.DataFrame, value_col: str = "best_cost", pair_col: str = "task_id",
                   group_col: str = "optimizer", *, alpha: float = 0.05, n_tests: int | None = None,
                   zero_method: str = "wilcox", alternative: str = "two-sided") -> pd.DataFrame:
    """Wilcoxon signed-rank test between every pair of groups (optimizers), paired by ``pair_col`` (task).

    Per group, ``value_col`` is first averaged over the rows of each task (the seeds): one value per task
    and group. Each pair (a, b) is tested on the tasks both have (``scipy.stats.wilcoxon`` on a − b).
    Columns: ``a``, ``b``, ``n_tasks`` (paired tasks), ``n_nonzero`` (tasks with a difference),
    ``mean_a``, ``mean_b`` (means of the per-task values), ``median_diff`` (median of a − b per task, in
    the unit of value_col, s for costs), ``statistic``, ``p_value``, ``p_bonferroni`` (× n_tests, default
    the number of pairs; capped at 1), ``significant`` (p_bonferroni < alpha), ``better`` (the group with
    the lower values: by the median difference, ties broken by the mean difference; empty when equal)
    and ``note``. When there is no pair or every difference is zero, p = 1 with a note (scipy would warn
    or fail there)."""
    from scipy.stats import wilcoxon

    cols = ["a", "b", "n_tasks", "n_nonzero", "mean_a", "mean_b", "median_diff", "statistic", "p_value",
            "p_bonferroni", "significant", "better", "note"]
    per_task = (df.dropna(subset=[value_col]).groupby([group_col, pair_col])[value_col].mean()
                .unstack(group_col))
    groups = _order_groups(per_task.columns)
    rows = []
    for a, b in combinations(groups, 2):
        pair = per_task[[a, b]].dropna()
        d = (pair[a] - pair[b]).to_numpy(float)
        n_nonzero = int(np.count_nonzero(d))
        row = {"a": a, "b": b, "n_tasks": len(pair), "n_nonzero": n_nonzero,
               "mean_a": float(pair[a].mean()) if len(pair) else np.nan,
               "mean_b": float(pair[b].mean()) if len(pair) else np.nan,
               "median_diff": float(np.median(d)) if d.size else np.nan,
               "statistic": np.nan, "p_value": 1.0, "note": ""}
        if d.size == 0:
            row["note"] = "no task run by both"
        elif n_nonzero == 0:
            row["note"] = "all differences zero"
        else:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                try:
                    res = wilcoxon(pair[a].to_numpy(float), pair[b].to_numpy(float), zero_method=zero_method,
                                   alternative=alternative)
                    stat, p = float(res.statistic), float(res.pvalue)
                except ValueError as e:  # older scipy versions raise on degenerate input
                    stat, p = np.nan, np.nan
                    row["note"] = f"scipy: {e}"
            row["statistic"] = stat
            if np.isnan(p):
                row["p_value"] = 1.0
                row["note"] = row["note"] or "test undefined (p set to 1)"
            else:
                row["p_value"] = p
                if n_nonzero < 6 and alternative == "two-sided":
                    row["note"] = f"only {n_nonzero} non-zero differences: p cannot fall below 0.05"
        sign = np.sign(row["median_diff"]) if d.size else 0.0
        if sign == 0 and d.size:
            sign = np.sign(float(np.mean(d)))
        row["better"] = a if sign < 0 else (b if sign > 0 else "")
        rows.append(row)
    out = pd.DataFrame(rows, columns=[c for c in cols if c not in ("p_bonferroni", "significant")])
    m = len(out) if n_tests is None else n_tests
    out["p_bonferroni"] = bonferroni(out["p_value"].to_numpy(float), m) if len(out) else []
    out["significant"] = out["p_bonferroni"] < alpha
    return out[cols]


# ---- highlighting ---------------------------------------------------------------------------------------
def highlight(row_estimates: Mapping[Hashable, float], row_cis: Mapping[Hashable, tuple[float, float]], *,
              better: Literal["lower", "higher"] | None = None) -> set:
    """The keys of a row (e.g. optimizers) whose estimate lies strictly outside all *other* CIs of the row.

    ``row_estimates``: key → mean; ``row_cis``: key → (low, high). An entry with a NaN mean is never
    highlighted; another entry with a NaN CI is not compared against; an entry with nothing to compare
    against is not highlighted. ``better="lower"`` also requires the estimate to be below every other
    CI, ``"higher"`` above (otherwise below *or* above each, as the study's definition)."""
    out = set()
    for key, est in row_estimates.items():
        if est is None or not np.isfinite(est):
            continue
        others = [row_cis[k] for k in row_estimates if k != key and k in row_cis]
        others = [(lo, hi) for lo, hi in others if np.isfinite(lo) and np.isfinite(hi)]
        if not others:
            continue
        if better == "lower":
            ok = all(est < lo for lo, _ in others)
        elif better == "higher":
            ok = all(est > hi for _, hi in others)
        else:
            ok = all(est < lo or est > hi for lo, hi in others)
        if ok:
            out.add(key)
    return out


# ---- curves over CPU time ---------------------------------------------------------------------------------
def curve_matrices(evals: pd.DataFrame, runs: pd.DataFrame, times: Sequence[float] | np.ndarray, *,
                   run_col: str = "run_id") -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Per run and time, what the run had found by then: ``(best, best_success, solved)``, each
    (n_runs, n_times) in the order of ``runs``.

    - ``best`` [s]: the lowest cost of the evaluations with ``cpu_time <= t``, never above the run's
      ``failure_cost`` (the failure cost before the first evaluation or while nothing succeeded);
    - ``best_success`` [s]: the lowest cost of the *successful* evaluations by t, NaN before the first;
    - ``solved``: whether an evaluation had succeeded by t.

    After a run's last evaluation its values stay at their final values. Runs without evaluations stay at
    the failure cost / NaN / False. ``times`` in s of CPU time since the run started."""
    t = np.asarray(times, float)
    n, nt = len(runs), t.size
    fail = runs["failure_cost"].to_numpy(float) if "failure_cost" in runs else np.full(n, np.inf)
    best = np.repeat(fail[:, None], nt, axis=1)
    best_s = np.full((n, nt), np.nan)
    solved = np.zeros((n, nt), bool)
    if len(evals) and n:
        by_run = {k: g for k, g in evals.groupby(run_col, sort=False)}
        for i, rid in enumerate(runs[run_col].to_numpy()):
            g = by_run.get(rid)
            if g is None or len(g) == 0:
                continue
            g = g.sort_values("cpu_time", kind="stable")
            ct = g["cpu_time"].to_numpy(float)
            cost = g["cost"].to_numpy(float)
            ok = g["success"].astype(str).str.lower().isin(["true", "1", "1.0"]).to_numpy()
            pos = np.searchsorted(ct, t, side="right")  # evaluations done by each t
            cm = np.minimum.accumulate(np.minimum(cost, fail[i]))
            has = pos > 0
            best[i, has] = cm[pos[has] - 1]
            cs = np.minimum.accumulate(np.where(ok, cost, np.inf))
            v = np.where(has, cs[np.maximum(pos - 1, 0)], np.inf)
            best_s[i] = np.where(np.isfinite(v), v, np.nan)
            solved[i] = np.isfinite(v)
    return best, best_s, solved


def _curve_frame(t: np.ndarray, est, low, high, n) -> pd.DataFrame:
    return pd.DataFrame({"time_s": t, "mean": est, "low": low, "high": high, "n": n})


def best_cost_curve(evals: pd.DataFrame, runs: pd.DataFrame, times: Sequence[float] | np.ndarray, *,
                    mode: Literal["all", "successful"] = "all", run_col: str = "run_id",
                    task_col: str = "task_id", n_resamples: int = 2000, confidence: float = 0.95,
                    method: Method = "rows", rng: np.random.Generator | int | None = None) -> pd.DataFrame:
    """Mean best cost so far [s] over runs at each CPU time t [s], with a bootstrap CI band over runs.

    ``mode="all"``: every run counts, with its failure cost until its first success (the curve the
    optimizer minimizes). ``mode="successful"``: the mean over the runs that have succeeded by t (NaN
    before any did) — the study's curve, which ends at Table 1's mean. Columns ``time_s``, ``mean``,
    ``low``, ``high``, ``n`` (runs in the mean). ``evals`` is the trace (``run_id``, ``cpu_time``,
    ``cost``, ``success``); ``runs`` one row per run (``run_id``, ``task_id``, ``failure_cost``)."""
    t = np.asarray(times, float)
    best, best_s, solved = curve_matrices(evals, runs, t, run_col=run_col)
    w = bootstrap_weights(len(runs), groups=runs[task_col].to_numpy() if task_col in runs else None,
                          n_resamples=n_resamples, method=method, rng=rng)
    if mode == "all":
        est, low, high = weighted_mean_ci(best, w, confidence=confidence)
        n = np.full(t.size, len(runs))
    elif mode == "successful":
        est, low, high = weighted_mean_ci(best_s, w, mask=solved, confidence=confidence)
        n = solved.sum(axis=0)
    else:
        raise ValueError(f"unknown mode {mode!r} (all | successful)")
    return _curve_frame(t, est, low, high, n)


def success_curve(evals: pd.DataFrame, runs: pd.DataFrame, times: Sequence[float] | np.ndarray, *,
                  run_col: str = "run_id", task_col: str = "task_id", n_resamples: int = 2000,
                  confidence: float = 0.95, method: Method = "rows",
                  rng: np.random.Generator | int | None = None) -> pd.DataFrame:
    """Share of runs with a successful evaluation by CPU time t [s], with a bootstrap CI band over runs.
    Columns ``time_s``, ``mean``, ``low``, ``high``, ``n`` (runs solved by t)."""
    t = np.asarray(times, float)
    _, _, solved = curve_matrices(evals, runs, t, run_col=run_col)
    w = bootstrap_weights(len(runs), groups=runs[task_col].to_numpy() if task_col in runs else None,
                          n_resamples=n_resamples, method=method, rng=rng)
    est, low, high = weighted_mean_ci(solved.astype(float), w, confidence=confidence)
    return _curve_frame(t, est, low, high, solved.sum(axis=0))
