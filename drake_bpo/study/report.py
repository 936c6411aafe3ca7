"""The report of a benchmark: Table 1, Figure 3, Wilcoxon tests and the comparison with the study.

It reads only the files a results folder holds — ``<dir>/runs/<run_id>/result.json`` (one flat record
per run) and ``<dir>/runs/<run_id>/trace.csv`` (one row per evaluation) — and knows no Drake. See
:mod:`drake_bpo.study.stats` for how the statistics are computed.

Written into the report folder: ``report.md`` (everything tied together), ``table1.csv`` /
``table1.md``, ``fig3_<set>_<space>.png``, ``curves.csv`` (the data of Figure 3), ``wilcoxon.csv``,
``paper_comparison.csv`` (when a set matches one of the study's), ``runs.csv`` (all runs, with an
``included`` column; runs whose status is not ``ok`` are left out of the statistics and listed).

Units: times and costs in s (the study's curves are in minutes and are converted), rates in [0, 1].
"""

from __future__ import annotations

import json
import math
import re
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from drake_bpo.errors import InputError
from drake_bpo.study import stats

# matplotlib is imported inside the plotting functions: the tables and tests need none of it

SET_ORDER = ["simple", "hard", "real", "edge_medium", "edge_hard"]
OPTIMIZER_ORDER = stats.OPTIMIZER_ORDER
SPACE_ORDER = ["xyz", "xyz_rotvec"]
#: our task set → the study's set name in paper_results
PAPER_SET = {"simple": "test_simple", "hard": "test_hard", "real": "test_realworld",
             "edge_medium": "test_edge_medium", "edge_hard": "test_edge_hard"}
#: our optimizer name → the study's (tpe and cmaes were not in the study: no published numbers)
PAPER_ALG = {"dummy": "Dummy", "random": "Random", "ga": "GA", "bo": "BO", "sgd": "SGD"}
PAPER_BUDGET_S = 1200.0
RUN_FIELDS = ["run_id", "task_id", "task_file", "task_set", "optimizer", "space", "seed", "budget_s",
              "failure_cost", "status", "error", "success", "best_cost", "first_success_cpu_s", "n_evals",
              "cpu_s", "valid"]
TRACE_FIELDS = ["eval", "cpu_time", "wall_time", "cost", "success", "stage", "reason", "params", "best_cost", "score"]
_REQUIRED = ["task_id", "optimizer", "space", "seed", "status"]
_REQUIRED_OK = ["success", "best_cost"]


def default_paper_dir() -> Path | None:
    """``../shared/bpo24/paper_results`` next to the project root, or None when it is not there."""
    p = Path(__file__).resolve().parents[2].parent / "shared" / "bpo24" / "paper_results"
    return p if p.is_dir() else None


def _order(values, known: list[str]) -> list:
    vals = list(dict.fromkeys(values))
    return [v for v in known if v in vals] + sorted((v for v in vals if v not in known), key=str)


def _to_bool(v: Any) -> bool:
    if isinstance(v, str):
        return v.strip().lower() in ("true", "1", "1.0", "yes")
    if v is None or (isinstance(v, float) and math.isnan(v)):
        return False
    return bool(v)


def _safe(name: str) -> str:
    return re.sub(r"[^A-Za-z0-9_.-]+", "-", str(name))


# ---- reading a results folder ----------------------------------------------------------------------------
def read_results(results_dir: str | Path) -> tuple[pd.DataFrame, pd.DataFrame]:
    """Read a results folder: ``(runs, evals)``.

    ``runs``: one row per ``runs/*/result.json`` with the record's fields (:data:`RUN_FIELDS`, missing ones
    NaN) plus ``run_dir`` and ``n_trace`` (trace rows read). A record that cannot be read or lacks a
    required field gets status ``unreadable`` and the reason in ``error``. ``evals``: the rows of every
    ``trace.csv`` with a ``run_id`` column (:data:`TRACE_FIELDS`). Raises InputError naming the folder when
    it does not exist or holds no run."""
    root = Path(results_dir)
    if not root.is_dir():
        raise InputError(root, "", "no such results folder")
    files = sorted((root / "runs").glob("*/result.json"))
    if not files:
        raise InputError(root, "runs", "no runs/*/result.json in the results folder")
    records, traces = [], []
    for f in files:
        rec: dict[str, Any] = {}
        try:
            rec = json.loads(f.read_text())
            if not isinstance(rec, dict):
                raise ValueError("not a JSON object")
            missing = [k for k in _REQUIRED if k not in rec]
            if not missing and rec.get("status") == "ok":
                missing = [k for k in _REQUIRED_OK if k not in rec or rec[k] is None]
            if missing:
                rec = {**rec, "status": "unreadable", "error": f"{f}: missing field(s) {', '.join(missing)}"}
        except (OSError, ValueError) as e:
            rec = {"status": "unreadable", "error": f"{f}: {e}"}
        rec.setdefault("run_id", f.parent.name)
        rec.setdefault("task_set", "other")
        rec["run_dir"] = str(f.parent)
        rec["n_trace"] = 0
        tf = f.parent / "trace.csv"
        if tf.is_file():
            try:
                tr = pd.read_csv(tf)
            except (pd.errors.EmptyDataError, pd.errors.ParserError, OSError):
                tr = pd.DataFrame(columns=TRACE_FIELDS)
            if len(tr):
                tr.insert(0, "run_id", rec["run_id"])
                traces.append(tr)
            rec["n_trace"] = len(tr)
        records.append(rec)
    runs = pd.DataFrame.from_records(records)
    for c in RUN_FIELDS:
        if c not in runs:
            runs[c] = np.nan
    runs = runs[RUN_FIELDS + [c for c in runs.columns if c not in RUN_FIELDS]]
    runs["success"] = runs["success"].map(_to_bool)
    runs["status"] = runs["status"].fillna("unreadable").astype(str)
    runs["task_set"] = runs["task_set"].fillna("other").astype(str)
    for c in ("best_cost", "budget_s", "failure_cost", "first_success_cpu_s", "cpu_s"):
        runs[c] = pd.to_numeric(runs[c], errors="coerce")
    evals = pd.concat(traces, ignore_index=True) if traces else pd.DataFrame(columns=["run_id", *TRACE_FIELDS])
    for c in ("cpu_time", "cost", "best_cost"):
        if c in evals:
            evals[c] = pd.to_numeric(evals[c], errors="coerce")
    if "success" in evals:
        evals["success"] = evals["success"].map(_to_bool)
    return runs, evals


# ---- the study's numbers ------------------------------------------------------------------------------------
def read_paper(paper_dir: str | Path) -> tuple[pd.DataFrame | None, pd.DataFrame | None]:
    """The study's published results: ``(summary, curves)``.

    ``summary``: final_1200s_summary.csv (action_space, set, alg, mean_cost_s, mean_success_rate).
    ``curves``: cost_success.csv in long form — columns space, set, alg, time_s (minutes × 60),
    mean_cost, low_cost, high_cost (low ≤ high: the file's low/high are swapped in places),
    mean_success_rate, low_success_rate, high_success_rate. The study's cost curve is the mean over the
    runs solved by then (it ends at Table 1's mean); its t = 0 row holds costs with a success rate of 0
    (a binning artefact) and is not used for comparisons. Either is None when its file is missing."""
    p = Path(paper_dir)
    summary = curves = None
    if (p / "final_1200s_summary.csv").is_file():
        summary = pd.read_csv(p / "final_1200s_summary.csv")
    if (p / "cost_success.csv").is_file():
        wide = pd.read_csv(p / "cost_success.csv")
        tcol = wide.columns[0]
        parts: dict[tuple[str, str, str], dict[str, np.ndarray]] = {}
        for c in wide.columns[1:]:
            bits = c.split(".")
            if len(bits) != 4:
                continue
            parts.setdefault(tuple(bits[:3]), {})[bits[3]] = wide[c].to_numpy(float)
        frames = []
        for (space, set_, alg), cols in parts.items():
            d = pd.DataFrame({"space": space, "set": set_, "alg": alg, "time_s": wide[tcol].to_numpy(float) * 60.0})
            for k in ("mean_cost", "low_cost", "high_cost", "mean_success_rate", "low_success_rate",
                      "high_success_rate"):
                d[k] = cols.get(k, np.full(len(wide), np.nan))
            for m in ("cost", "success_rate"):
                lo, hi = d[f"low_{m}"].to_numpy(), d[f"high_{m}"].to_numpy()
                d[f"low_{m}"], d[f"high_{m}"] = np.fmin(lo, hi), np.fmax(lo, hi)
            frames.append(d)
        curves = pd.concat(frames, ignore_index=True) if frames else None
    return summary, curves


# ---- the tables ------------------------------------------------------------------------------------------
def table1(runs: pd.DataFrame, *, n_boot: int = 2000, seed: int = 0, confidence: float = 0.95,
           method: stats.Method = "rows") -> pd.DataFrame:
    """Table 1 from the included runs: one row per set × space × optimizer with n_runs, n_tasks,
    n_success, budget_s (the budget(s) of the runs, s), mean_cost_s / cost_low_s / cost_high_s (mean best
    cycle time over successful runs and its CI, s), success_rate / success_low / success_high, and
    cost_highlight / success_highlight (lowest mean cost / highest success rate outside all other CIs
    of the set × space row)."""
    rng = np.random.default_rng(seed)
    rows = []
    for set_ in _order(runs["task_set"], SET_ORDER):
        for space in _order(runs.loc[runs.task_set == set_, "space"], SPACE_ORDER):
            cell = runs[(runs.task_set == set_) & (runs.space == space)]
            block = []
            for opt in _order(cell["optimizer"], OPTIMIZER_ORDER):
                g = cell[cell.optimizer == opt]
                s = stats.run_summary(g, n_resamples=n_boot, confidence=confidence, method=method, rng=rng)
                budgets = sorted(set(g["budget_s"].dropna().tolist()))
                block.append({"set": set_, "space": space, "optimizer": opt,
                              "budget_s": "/".join(f"{b:g}" for b in budgets), **s})
            est_c = {r["optimizer"]: r["mean_cost_s"] for r in block}
            ci_c = {r["optimizer"]: (r["cost_low_s"], r["cost_high_s"]) for r in block}
            est_s = {r["optimizer"]: r["success_rate"] for r in block}
            ci_s = {r["optimizer"]: (r["success_low"], r["success_high"]) for r in block}
            hc = stats.highlight(est_c, ci_c, better="lower")
            hs = stats.highlight(est_s, ci_s, better="higher")
            for r in block:
                r["cost_highlight"] = r["optimizer"] in hc
                r["success_highlight"] = r["optimizer"] in hs
            rows.extend(block)
    cols = ["set", "space", "optimizer", "budget_s", "n_runs", "n_tasks", "n_success", "mean_cost_s", "cost_low_s",
            "cost_high_s", "cost_highlight", "success_rate", "success_low", "success_high", "success_highlight"]
    return pd.DataFrame(rows, columns=cols)


def _fmt(x: float, nd: int = 2) -> str:
    return "–" if x is None or not np.isfinite(x) else f"{x:.{nd}f}"


def table1_markdown(t1: pd.DataFrame, confidence: float = 0.95) -> str:
    """Table 1 as two Markdown tables (rows set × space, columns optimizers); highlighted means in bold."""
    opts = _order(t1["optimizer"], OPTIMIZER_ORDER)
    pct = f"{100 * confidence:g}%"
    out = []
    for title, est, lo, hi, hl, scale, unit in (
            (f"Mean best cycle time over successful runs [s], {pct} CI", "mean_cost_s", "cost_low_s",
             "cost_high_s", "cost_highlight", 1.0, ""),
            (f"Success rate [%], {pct} CI", "success_rate", "success_low", "success_high", "success_highlight",
             100.0, "")):
        out.append(f"**{title}**\n")
        out.append("| set | space | budget [s] | " + " | ".join(opts) + " |")
        out.append("|---|---|---|" + "---|" * len(opts))
        for (set_, space), g in t1.groupby(["set", "space"], sort=False):
            cells = []
            for o in opts:
                r = g[g.optimizer == o]
                if r.empty:
                    cells.append("")
                    continue
                r = r.iloc[0]
                v = f"{_fmt(r[est] * scale, 1 if scale != 1 else 2)}{unit}"
                if r[hl]:
                    v = f"**{v}**"
                ci = f"[{_fmt(r[lo] * scale, 1 if scale != 1 else 2)}, {_fmt(r[hi] * scale, 1 if scale != 1 else 2)}]"
                cells.append(f"{v} {ci} (n={int(r['n_runs'])})" if est == "success_rate" else f"{v} {ci}")
            budgets = "/".join(sorted(set("/".join(g["budget_s"].astype(str)).split("/")) - {""}))
            out.append(f"| {set_} | {space} | {budgets} | " + " | ".join(cells) + " |")
        out.append("")
    return "\n".join(out)


#: how the Wilcoxon tests pair runs: by task (the mean over seeds), or by task and seed
PAIRINGS = ("task", "task-seed")


def wilcoxon_table(runs: pd.DataFrame, *, value_col: str = "best_cost", alpha: float = 0.05,
                   pair_by: str = "task") -> pd.DataFrame:
    """Wilcoxon signed-rank tests between every pair of optimizers per set × space, on ``value_col``
    (best cost, s: the failure cost for failed runs) paired by task (``pair_by="task"``: the mean over
    seeds per task) or by task and seed (``"task-seed"``: one pair per run); Bonferroni over the pairs of
    each set × space.

    With few tasks the per-task pairing cannot reach significance at all: with n pairs that differ the
    smallest exact two-sided p is 2/2ⁿ, so 9 tasks and the 21 pairs of seven optimizers give at best
    0.0039 × 21 = 0.082. Pairing by task and seed multiplies n by the seeds; its pairs share a task, so
    they are not independent, and a significant result says the optimizers differ on these tasks."""
    if pair_by not in PAIRINGS:
        raise ValueError(f"pair_by must be one of {PAIRINGS}, but got {pair_by!r}")
    if pair_by == "task-seed":
        runs = runs.assign(task_id=runs["task_id"].astype(str) + " #s" + runs["seed"].astype(str))
    frames = []
    for set_ in _order(runs["task_set"], SET_ORDER):
        for space in _order(runs.loc[runs.task_set == set_, "space"], SPACE_ORDER):
            cell = runs[(runs.task_set == set_) & (runs.space == space)]
            if cell["optimizer"].nunique() < 2:
                continue
            w = stats.wilcoxon_pairs(cell, value_col, "task_id", "optimizer", alpha=alpha)
            w.insert(0, "space", space)
            w.insert(0, "set", set_)
            frames.append(w)
    if not frames:
        return pd.DataFrame(columns=["set", "space", "a", "b", "n_tasks", "n_nonzero", "mean_a", "mean_b",
                                     "median_diff", "statistic", "p_value", "p_bonferroni", "significant",
                                     "better", "note"])
    return pd.concat(frames, ignore_index=True)


def _wilcoxon_markdown(w: pd.DataFrame) -> str:
    if w.empty:
        return "No set × space with at least two optimizers.\n"
    out = []
    for (set_, space), g in w.groupby(["set", "space"], sort=False):
        out.append(f"**{set_} · {space}** ({len(g)} pairs; Bonferroni × {len(g)})\n")
        out.append("| a | b | tasks | median a−b [s] | p | p (Bonferroni) | significant | better | note |")
        out.append("|---|---|---|---|---|---|---|---|---|")
        for r in g.itertuples():
            out.append(f"| {r.a} | {r.b} | {r.n_tasks} | {_fmt(r.median_diff, 3)} | {r.p_value:.3g} | "
                       f"{r.p_bonferroni:.3g} | {'yes' if r.significant else 'no'} | {r.better} | {r.note} |")
        out.append("")
    return "\n".join(out)


def paper_comparison(t1: pd.DataFrame, summary: pd.DataFrame | None,
                     curves: pd.DataFrame | None) -> pd.DataFrame:
    """Our Table 1 next to the study's for the sets that match (:data:`PAPER_SET`): the study's mean cost
    [s] and success rate after its 1200 s budget, and from its curves at the last time ≤ our budget
    (NaN when our budget is below the curves' first mark, 30 s)."""
    rows = []
    for r in t1.itertuples():
        pset, palg = PAPER_SET.get(r.set), PAPER_ALG.get(r.optimizer)
        if pset is None or palg is None:
            continue
        row = {"set": r.set, "space": r.space, "optimizer": r.optimizer, "paper_set": pset, "paper_alg": palg,
               "budget_s": r.budget_s, "n_tasks": r.n_tasks, "n_runs": r.n_runs,
               "mean_cost_s": r.mean_cost_s, "cost_low_s": r.cost_low_s, "cost_high_s": r.cost_high_s,
               "success_rate": r.success_rate, "success_low": r.success_low, "success_high": r.success_high,
               "paper_budget_s": PAPER_BUDGET_S, "paper_mean_cost_s": np.nan, "paper_success_rate": np.nan,
               "paper_time_at_budget_s": np.nan, "paper_cost_at_budget_s": np.nan,
               "paper_success_at_budget": np.nan}
        if summary is not None:
            s = summary[(summary.action_space == r.space) & (summary.set == pset) & (summary.alg == palg)]
            if len(s):
                row["paper_mean_cost_s"] = float(s.mean_cost_s.iloc[0])
                row["paper_success_rate"] = float(s.mean_success_rate.iloc[0])
        if curves is not None and r.budget_s:
            b = max(float(x) for x in str(r.budget_s).split("/"))
            c = curves[(curves.space == r.space) & (curves.set == pset) & (curves.alg == palg)
                       & (curves.time_s > 0) & (curves.time_s <= b + 1e-9)]
            if len(c):
                last = c.sort_values("time_s").iloc[-1]
                row["paper_time_at_budget_s"] = float(last.time_s)
                row["paper_cost_at_budget_s"] = float(last.mean_cost)
                row["paper_success_at_budget"] = float(last.mean_success_rate)
        if summary is not None or curves is not None:
            rows.append(row)
    return pd.DataFrame(rows)


def _pct(x: float) -> str:
    return "–" if x is None or not np.isfinite(x) else f"{100 * x:.1f}%"


def _paper_markdown(pc: pd.DataFrame, runs: pd.DataFrame) -> str:
    out = ["Our numbers next to the study's published ones (`final_1200s_summary.csv` after **1200 s** of CPU "
           "time per run, and its curves `cost_success.csv` at the last half-minute mark within our budget). "
           "Our budgets are listed per row; with a shorter budget our numbers are expected to be worse.", ""]
    if (pc["set"] == "simple").any():
        out.append(_simple_split_note(runs))
        out.append("")
    out.append("| set | space | optimizer | budget [s] | our cost [s] | study cost @1200 s | study cost @budget | "
               "our success | study success @1200 s | study success @budget |")
    out.append("|---|---|---|---|---|---|---|---|---|---|")
    for r in pc.itertuples():
        at = "" if not np.isfinite(r.paper_time_at_budget_s) else f" (t={r.paper_time_at_budget_s:g} s)"
        ours_c = f"{_fmt(r.mean_cost_s)} [{_fmt(r.cost_low_s)}, {_fmt(r.cost_high_s)}]"
        ours_s = f"{_pct(r.success_rate)} [{_pct(r.success_low)}, {_pct(r.success_high)}]"
        out.append(f"| {r.set} → {r.paper_set} | {r.space} | {r.optimizer} → {r.paper_alg} | {r.budget_s} | "
                   f"{ours_c} | {_fmt(r.paper_mean_cost_s)} | {_fmt(r.paper_cost_at_budget_s)}{at} | "
                   f"{ours_s} | {_pct(r.paper_success_rate)} | {_pct(r.paper_success_at_budget)} |")
    out.append("")
    return "\n".join(out)


def _simple_split_note(runs: pd.DataFrame) -> str:
    files = runs.loc[runs.task_set == "simple", "task_file"].dropna().astype(str).unique()
    idx = []
    for f in files:
        p = Path(f)
        if p.parent.name == "3g_3o" and p.stem.isdigit():
            idx.append(int(p.stem))
    note = ("Note: the study's `test_simple` is its *test* split (`3g_3o/70..99`); its tuning split is "
            "`3g_3o/0..69`.")
    if idx:
        n_tune = sum(i < 70 for i in idx)
        if n_tune == len(idx):
            note += f" All {len(idx)} of our simple tasks are from the tuning split: the rows compare different tasks."
        else:
            note += (f" Of our {len(idx)} simple tasks, {n_tune} are from the tuning split and {len(idx) - n_tune} "
                     "from the test split.")
    else:
        note += (" Our simple tasks are taken to be the tuning split (their files do not say): the rows compare "
                 "different tasks.")
    return note


# ---- Figure 3 --------------------------------------------------------------------------------------------
def curves_table(runs: pd.DataFrame, evals: pd.DataFrame, *, n_boot: int = 2000, seed: int = 0,
                 n_times: int = 201, confidence: float = 0.95, method: stats.Method = "rows") -> pd.DataFrame:
    """Figure 3's data: per set × space × optimizer and CPU time [s] (0 to the largest budget of the set ×
    space, ``n_times`` points), the mean best cycle time over the runs solved by then (``cost_*``, s), the
    mean best cost over all runs with the failure cost while unsolved (``cost_all_*``, s) and the success
    rate (``success_*``), each with its bootstrap CI band."""
    rng = np.random.default_rng(seed)
    frames = []
    for set_ in _order(runs["task_set"], SET_ORDER):
        for space in _order(runs.loc[runs.task_set == set_, "space"], SPACE_ORDER):
            cell = runs[(runs.task_set == set_) & (runs.space == space)]
            tmax = cell["budget_s"].max()
            if not np.isfinite(tmax) or tmax <= 0:
                ct = evals.loc[evals.run_id.isin(cell.run_id), "cpu_time"] if len(evals) else pd.Series(dtype=float)
                tmax = float(ct.max()) if len(ct) and np.isfinite(ct.max()) and ct.max() > 0 else 1.0
            times = np.linspace(0.0, float(tmax), n_times)
            for opt in _order(cell["optimizer"], OPTIMIZER_ORDER):
                g = cell[cell.optimizer == opt].sort_values(["task_id", "seed"], key=lambda s: s.astype(str))
                ev = evals[evals.run_id.isin(g.run_id)] if len(evals) else evals
                # what stats.best_cost_curve / success_curve compute, from one pass over the traces and
                # one set of resamples shared by the three curves
                best, best_s, solved = stats.curve_matrices(ev, g, times)
                w = stats.bootstrap_weights(len(g), groups=g["task_id"].to_numpy(), n_resamples=n_boot,
                                            method=method, rng=rng)
                cs = stats.weighted_mean_ci(best_s, w, mask=solved, confidence=confidence)
                ca = stats.weighted_mean_ci(best, w, confidence=confidence)
                sc = stats.weighted_mean_ci(solved.astype(float), w, confidence=confidence)
                frames.append(pd.DataFrame({
                    "set": set_, "space": space, "optimizer": opt, "time_s": times,
                    "cost_mean_s": cs[0], "cost_low_s": cs[1], "cost_high_s": cs[2], "n_solved": solved.sum(axis=0),
                    "cost_all_mean_s": ca[0], "cost_all_low_s": ca[1], "cost_all_high_s": ca[2],
                    "success_mean": sc[0], "success_low": sc[1], "success_high": sc[2],
                    "n_runs": len(g)}))
    return pd.concat(frames, ignore_index=True) if frames else pd.DataFrame()


def _colors(opts: list[str]) -> dict[str, Any]:
    import matplotlib

    cmap = matplotlib.colormaps["tab10"]
    known = {o: cmap(i) for i, o in enumerate(OPTIMIZER_ORDER)}
    extra = [o for o in opts if o not in known]
    return {**known, **{o: cmap(len(OPTIMIZER_ORDER) + i) for i, o in enumerate(extra)}}


def plot_fig3(curves: pd.DataFrame, set_: str, space: str, path: Path,
              paper_curves: pd.DataFrame | None = None) -> Path:
    """One Figure 3 panel pair (mean best cycle time over successful runs, success rate) over CPU time [s]
    with CI bands, for one set × space; the study's curves dashed when given. Log time axis when the
    study's curves reach far beyond our budget. Writes a PNG."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure
    from matplotlib.ticker import FuncFormatter

    c = curves[(curves.set == set_) & (curves.space == space)]
    opts = _order(c["optimizer"], OPTIMIZER_ORDER)
    colors = _colors(opts)
    tmax = float(c["time_s"].max())
    pc = None
    if paper_curves is not None and set_ in PAPER_SET:
        pc = paper_curves[(paper_curves.space == space) & (paper_curves.set == PAPER_SET[set_])]
        pc = pc if len(pc) else None
    log_x = pc is not None and tmax < 0.5 * float(pc["time_s"].max())
    fig = Figure(figsize=(11, 4.2), dpi=100)  # no pyplot: the Agg canvas, no global backend state
    FigureCanvasAgg(fig)
    axes = fig.subplots(1, 2)
    for opt in opts:
        d = c[c.optimizer == opt]
        if log_x:
            d = d[d.time_s > 0]
        col = colors[opt]
        for ax, m, lo, hi in ((axes[0], "cost_mean_s", "cost_low_s", "cost_high_s"),
                              (axes[1], "success_mean", "success_low", "success_high")):
            scale = 100.0 if ax is axes[1] else 1.0
            ax.plot(d.time_s, d[m] * scale, color=col, label=opt, lw=1.8)
            ax.fill_between(d.time_s, d[lo] * scale, d[hi] * scale, color=col, alpha=0.2, lw=0)
        if pc is not None and opt in PAPER_ALG:
            p = pc[(pc.alg == PAPER_ALG[opt]) & (pc.time_s > 0)].sort_values("time_s")  # t = 0: a binning artefact
            if not log_x:
                p = p[p.time_s <= tmax + 1e-9]
            if len(p):
                axes[0].plot(p.time_s, p.mean_cost, color=col, ls="--", lw=1.2, label=f"study {PAPER_ALG[opt]}")
                axes[1].plot(p.time_s, 100 * p.mean_success_rate, color=col, ls="--", lw=1.2)
    for ax in axes:
        ax.set_xlabel("CPU time [s]")
        ax.grid(True, alpha=0.3)
        if log_x:
            ax.set_xscale("log")
            ax.xaxis.set_major_formatter(FuncFormatter(lambda v, _: f"{v:g}"))  # plain labels, no mathtext
            ax.axvline(tmax, color="0.5", ls=":", lw=1.0)
        else:
            ax.set_xlim(0, tmax)
    axes[0].set_ylabel("mean best cycle time of solved runs [s]")
    axes[1].set_ylabel("success rate [%]")
    axes[1].set_ylim(-2, 102)
    axes[0].legend(fontsize=7, ncol=2)
    title = f"{set_} · {space}: mean and 95% bootstrap CI over tasks × seeds"
    if pc is not None:
        title += f"; dashed: study ({PAPER_SET[set_]}, 1200 s budget)"
        if log_x:
            title += f"; dotted: our budget {tmax:g} s"
    fig.suptitle(title, fontsize=10)
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path)
    return path


# ---- the report ------------------------------------------------------------------------------------------
#: the files :func:`write_report` writes into its folder (and ``fig3_*.png``); report.md's first line starts with
#: :data:`REPORT_TITLE`
REPORT_FILES = ("runs.csv", "table1.csv", "table1.md", "wilcoxon.csv", "curves.csv", "paper_comparison.csv",
                "report.md")
REPORT_TITLE = "# Benchmark report: "


def foreign_report_files(out_dir: str | Path) -> list[str]:
    """The files of ``out_dir`` that :func:`write_report` would replace but did not write: [] when the
    folder holds none of its file names, or holds an earlier report (report.md that starts with
    :data:`REPORT_TITLE`); else the names it would replace."""
    out = Path(out_dir)
    if not out.is_dir():
        return []
    names = [n for n in REPORT_FILES if (out / n).exists()] + sorted(p.name for p in out.glob("fig3_*.png"))
    try:
        with open(out / "report.md", encoding="utf-8", errors="replace") as fh:
            if fh.read(len(REPORT_TITLE)) == REPORT_TITLE:
                return []
    except OSError:
        pass
    return names


def write_report(results_dir: str | Path, out_dir: str | Path, *, paper_dir: str | Path | None = None,
                 n_boot: int = 2000, seed: int = 0, method: stats.Method = "rows",
                 pair_by: str = "task") -> dict[str, Path]:
    """Write the report of a results folder into ``out_dir``; returns {file name: path} of what was written.

    ``paper_dir``: the study's paper_results folder to compare with (None: no comparison). ``n_boot``
    bootstrap resamples, ``seed`` their random seed, ``method`` ``rows`` (runs resampled jointly) or
    ``hierarchical`` (tasks, then seeds within tasks), ``pair_by`` the Wilcoxon tests' pairing (see
    :func:`wilcoxon_table`). Runs whose status is not ``ok`` are excluded from
    the statistics and listed in report.md."""
    runs_all, evals = read_results(results_dir)
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    summary = pcurves = None
    if paper_dir is not None:
        if not Path(paper_dir).is_dir():
            raise InputError(paper_dir, "", "no such paper_results folder")
        summary, pcurves = read_paper(paper_dir)
    written: dict[str, Path] = {}

    runs_all = runs_all.copy()
    runs_all["included"] = runs_all["status"] == "ok"
    runs = runs_all[runs_all["included"]].copy()
    evals_in = evals[evals.run_id.isin(runs.run_id)] if len(evals) else evals

    p = out / "runs.csv"
    runs_all.to_csv(p, index=False)
    written[p.name] = p

    t1 = table1(runs, n_boot=n_boot, seed=seed, method=method) if len(runs) else table1(runs.iloc[:0])
    p = out / "table1.csv"
    t1.to_csv(p, index=False)
    written[p.name] = p
    t1_md = table1_markdown(t1) if len(t1) else "No run with status ok.\n"
    p = out / "table1.md"
    p.write_text(t1_md)
    written[p.name] = p

    w = wilcoxon_table(runs, pair_by=pair_by) if len(runs) else wilcoxon_table(runs.iloc[:0])
    p = out / "wilcoxon.csv"
    w.to_csv(p, index=False)
    written[p.name] = p

    figs: list[Path] = []
    if len(runs):
        cv = curves_table(runs, evals_in, n_boot=n_boot, seed=seed, method=method)
        p = out / "curves.csv"
        cv.to_csv(p, index=False)
        written[p.name] = p
        for (set_, space), _ in cv.groupby(["set", "space"], sort=False):
            p = plot_fig3(cv, set_, space, out / f"fig3_{_safe(set_)}_{_safe(space)}.png", pcurves)
            written[p.name] = p
            figs.append(p)

    pc = paper_comparison(t1, summary, pcurves) if (summary is not None or pcurves is not None) else pd.DataFrame()
    if len(pc):
        p = out / "paper_comparison.csv"
        pc.to_csv(p, index=False)
        written[p.name] = p

    md = _report_markdown(Path(results_dir), runs_all, runs, t1_md, w, figs, pc, paper_dir, n_boot, seed, method,
                          pair_by)
    p = out / "report.md"
    p.write_text(md)
    written[p.name] = p
    return written


def _report_markdown(results_dir: Path, runs_all: pd.DataFrame, runs: pd.DataFrame, t1_md: str, w: pd.DataFrame,
                     figs: list[Path], pc: pd.DataFrame, paper_dir, n_boot: int, seed: int, method: str,
                     pair_by: str = "task") -> str:
    L = [f"{REPORT_TITLE}`{results_dir}`", ""]
    L += ["## Runs", ""]
    st = runs_all["status"].value_counts()
    L.append(f"{len(runs_all)} runs in the folder, {len(runs)} with status `ok` included in the statistics; "
             + ", ".join(f"{k}: {v}" for k, v in st.items()) + ".")
    L.append("")
    if len(runs):
        L += ["| set | space | optimizers | tasks | seeds | runs | budget [s] | failure cost [s] |",
              "|---|---|---|---|---|---|---|---|"]
        for set_ in _order(runs["task_set"], SET_ORDER):
            for space in _order(runs.loc[runs.task_set == set_, "space"], SPACE_ORDER):
                g = runs[(runs.task_set == set_) & (runs.space == space)]
                b = "/".join(f"{x:g}" for x in sorted(g["budget_s"].dropna().unique())) or "?"
                fc = "/".join(f"{x:g}" for x in sorted(g["failure_cost"].dropna().unique())) or "?"
                L.append(f"| {set_} | {space} | {', '.join(_order(g.optimizer, OPTIMIZER_ORDER))} | "
                         f"{g.task_id.nunique()} | {g.seed.nunique()} | {len(g)} | {b} | {fc} |")
        L.append("")
        if "valid" in runs:
            bad = runs[runs.success & runs["valid"].notna() & ~runs["valid"].map(_to_bool)]
            if len(bad):
                L.append(f"{len(bad)} successful runs whose solution failed re-validation (`valid` false): "
                         + ", ".join(f"`{r}`" for r in bad.run_id) + ". They are counted as recorded.")
                L.append("")
    ex = runs_all[~runs_all["included"]]
    if len(ex):
        L += ["### Excluded runs (status not `ok`)", "", "| run | task | optimizer | space | seed | status | error |",
              "|---|---|---|---|---|---|---|"]
        for r in ex.itertuples():
            err = str(r.error) if isinstance(r.error, str) else ""
            err = err.replace("|", "\\|").replace("\n", " ")[:200]
            L.append(f"| {r.run_id} | {r.task_id} | {r.optimizer} | {r.space} | {r.seed} | {r.status} | {err} |")
        L.append("")
    L += ["## How the statistics are computed", "",
          f"- Means with {n_boot}-resample percentile bootstrap 95% confidence intervals (random seed {seed}). "
          + ("The runs of a set × space × optimizer (one per task × seed) are resampled jointly with replacement."
             if method == "rows" else
             "Tasks are resampled with replacement, then the seeds (runs) of each drawn task with replacement."),
          "- Mean best cycle time: over the *successful* runs only (– if none); its CI resamples all runs and "
          "takes the mean over the successful runs of each resample (resamples without one are dropped). "
          "Success rate: share of runs with a successful evaluation.",
          "- Highlighted (bold; `*_highlight` in table1.csv): the lowest mean cycle time / highest success rate "
          "of a row when it lies outside the CIs of all other optimizers of the row.",
          "- Wilcoxon signed-rank tests (scipy, two-sided) between every pair of optimizers per set × space, on "
          + ("the best cost per task (failure cost for failed runs) averaged over seeds; only tasks both ran are "
             "paired" if pair_by == "task" else
             "the best cost per run (failure cost for failed runs), paired by task and seed (`--pair-by "
             "task-seed`: the pairs of one task are not independent)")
          + "; zero differences dropped; Bonferroni: p × number of pairs of the set × space, capped at 1; "
          "significant at 0.05. With n differing pairs the smallest attainable p is 2/2^n before the correction.",
          "- Figure 3: per CPU time t, the mean best cycle time over the runs solved by t and the share of runs "
          "solved by t, with bootstrap CI bands over runs; a run keeps its final value after its last "
          "evaluation. `curves.csv` also holds the mean over all runs with the failure cost while unsolved.",
          ""]
    L += ["## Table 1", "", t1_md, ""]
    if figs:
        L += ["## Figure 3", ""]
        L += [f"![{f.stem}]({f.name})" for f in figs]
        L.append("")
    L += ["## Wilcoxon signed-rank tests (Bonferroni)", "", _wilcoxon_markdown(w), ""]
    L += ["## Comparison with the study", ""]
    if len(pc):
        L.append(f"Study results from `{paper_dir}`.")
        L.append("")
        L.append(_paper_markdown(pc, runs))
    elif paper_dir is None:
        L.append("No paper_results folder given.")
    else:
        L.append(f"No set of ours matches one of the study's ({', '.join(PAPER_SET)}), or `{paper_dir}` holds "
                 "neither final_1200s_summary.csv nor cost_success.csv.")
    L.append("")
    return "\n".join(L)
