"""The documentation's results page, generated from result CSVs: `docs/results.md` and its plots.

Every table and plot on the page comes from a CSV, and states the code version (the `drake_bpo` commit the
runs recorded), the robot and the date the runs finished. Two steps:

* ``--collect OUT`` copies the columns the page needs from benchmark folders under OUT (each folder's
  ``index.csv``, as ``drake-bpo bench`` writes it) into small snapshots in ``docs/data/`` (committed, so the page
  builds on a clean clone). A folder that is not there is said and its snapshot left as it is.
* Then (always) the page is written from the snapshots and ``studies/best_known.csv``. A CSV that is missing is
  said on stderr and on the page, in the place of its figure.

    python studies/results_page.py                       # the page from the committed CSVs
    python studies/results_page.py --collect out         # refresh the snapshots from bench folders, then the page
    python studies/results_page.py --page /tmp/r/results.md   # write elsewhere (its plots beside it)

Units: cycle times and CPU times in s, gaps in % of the best known.
"""

from __future__ import annotations

import argparse
import json
import sys
from dataclasses import dataclass
from pathlib import Path

import pandas as pd

ROOT = Path(__file__).resolve().parents[1]
DATA = ROOT / "docs" / "data"
PAGE = ROOT / "docs" / "results.md"
BEST_KNOWN = ROOT / "studies" / "best_known.csv"

# The columns a snapshot keeps of a bench index.csv (the rest: configuration, versions, host, pid).
COLUMNS = ["run_id", "task_id", "task_set", "optimizer", "space", "seed", "budget_s", "goal_order", "status",
           "success", "valid", "best_cost", "n_evals", "cpu_s", "finished", "robot"]


@dataclass(frozen=True)
class Snapshot:
    """One snapshot CSV of `docs/data/`: the bench folders (under the collected OUT) it is copied from, each
    with its label, and the command that made those folders."""

    name: str
    folders: tuple[tuple[str, str], ...]
    made_by: str

    def path(self, data: Path) -> Path:
        """Its CSV in the folder ``data`` (default `docs/data/`)."""
        return data / f"{self.name}.csv"


SNAPSHOTS = {
    "polish": Snapshot(
        "polish", (("polish27/plain", "plain"), ("polish27/polish", "polished")),
        "studies/bench_polish.py run (random, tpe, sgd; 60 s CPU; seed 1; xyz_rotvec; --polish 0 and 0.1)"),
    "closed_form_ik": Snapshot(
        "closed_form_ik", tuple((f"quality26/{code}_{i}", code) for code in ("before", "after") for i in range(10)),
        "drake-bpo bench --tasks .../5g_5o/$i.json --optimizers random sgd --spaces xyz --seeds 1 --budget 60 "
        "--workers 1 --goal-order file, with the code before closed-form IK and after it"),
    "fast_evaluation": Snapshot(
        "fast_evaluation",
        tuple((f"bench_eval_bounds3/quality_{code}_hard/{i}", code) for code in ("before", "after") for i in range(10)),
        "studies/bench_eval.py quality --python ../old/.venv/bin/python --budget 60 --sets hard --out "
        "out/bench_eval_bounds3 (drake-bpo bench of random, sgd, tpe on BPO24 hard 0-9; seed 1; xyz; file order; "
        "60 s CPU), the code before closed-form IK and the landed code (closed-form IK, the distance bounds and the "
        "collision screen) task by task in turn"),
    "long_random": Snapshot(
        "long_random", (("best_known/long_random", "300 s"),),
        "drake-bpo bench (random search, 300 s CPU, seed 1, xyz_rotvec, free goal order): the long runs of the "
        "best-known table"),
}


# ---- collecting: bench folders -> snapshots ---------------------------------------------------------------
def _code(versions: object) -> str:
    """The short drake_bpo commit a run recorded (``+dirty`` kept), or "not recorded"."""
    if not isinstance(versions, str) or not versions.strip():
        return "not recorded"
    commit = json.loads(versions).get("drake_bpo_commit") or ""
    head, _, dirty = commit.partition("+")
    return head[:7] + (f"+{dirty}" if dirty else "") if head else "not recorded"


def _polish_share(config: object) -> float:
    """The polish share of a run's configuration (0 when it recorded none)."""
    if not isinstance(config, str) or not config.strip():
        return 0.0
    return float((json.loads(config).get("polish") or {}).get("share", 0.0))


def _shown(path: Path) -> Path:
    """``path`` relative to the repository when it lies in it."""
    return path.relative_to(ROOT) if path.is_relative_to(ROOT) else path


def collect(snapshot: Snapshot, out: Path, data: Path) -> bool:
    """Write ``snapshot`` into ``data`` from the index.csv files of its folders under ``out``; False (and said)
    when one is missing, leaving the snapshot as it was."""
    frames = []
    for folder, label in snapshot.folders:
        index = out / folder / "index.csv"
        if not index.is_file():
            print(f"results_page: {index}: missing, so {_shown(snapshot.path(data))} is left as it is "
                  f"(made by: {snapshot.made_by})", file=sys.stderr)
            return False
        raw = pd.read_csv(index, dtype=str, keep_default_na=False)
        frame = raw.reindex(columns=COLUMNS, fill_value="")
        frame.insert(0, "label", label)
        frame["code"] = raw["versions"].map(_code) if "versions" in raw else "not recorded"
        frame["polish"] = raw["config"].map(_polish_share) if "config" in raw else 0.0
        frames.append(frame)
    data.mkdir(parents=True, exist_ok=True)
    pd.concat(frames, ignore_index=True).to_csv(snapshot.path(data), index=False)
    print(f"results_page: wrote {_shown(snapshot.path(data))} from {len(frames)} folder(s) under {out}")
    return True


# ---- the page: snapshots -> tables and plots ----------------------------------------------------------------
def _read(path: Path, lines: list[str]) -> pd.DataFrame | None:
    """The CSV at ``path``, or None with the reason said on stderr and on the page."""
    if not path.is_file():
        shown = _shown(path)
        print(f"results_page: {shown}: missing; its figure is left out", file=sys.stderr)
        lines += [f"*Not generated: `{shown}` is missing (see `studies/results_page.py --help`).*", ""]
        return None
    return pd.read_csv(path, keep_default_na=False)


def _robot(values: pd.Series) -> str:
    """The robot of a set of runs in words (an empty `robot` column is the bundled modular robot)."""
    names = sorted({str(v) for v in values})
    return ", ".join("the bundled modular robot (modrob-gen2-like)" if n == "" else f"`{n}`" for n in names)


def _codes(frame: pd.DataFrame) -> list[str]:
    """The code versions the runs recorded."""
    return sorted({str(c) for c in frame["code"]})


def _dates(frame: pd.DataFrame) -> str:
    """The day the runs finished, or the first and last."""
    days = sorted({str(f)[:10] for f in frame["finished"] if str(f)})
    return days[0] if len(days) == 1 else f"{days[0]} to {days[-1]}" if days else "not recorded"


def _provenance(frame: pd.DataFrame, made_by: str, source: str) -> str:
    """The line under a figure's title: code version, robot, date and the command that made the runs."""
    codes = ", ".join(f"`{c}`" if c != "not recorded" else c for c in _codes(frame))
    return (f"Code {codes}; robot: {_robot(frame['robot'])}; runs finished {_dates(frame)}; from `{source}`, "
            f"made by {made_by}.")


def _table(frame: pd.DataFrame) -> list[str]:
    """A Markdown table of ``frame``'s values as they are."""
    head = "| " + " | ".join(frame.columns) + " |"
    rule = "|" + "|".join("---" for _ in frame.columns) + "|"
    return [head, rule, *("| " + " | ".join(str(v) for v in row) + " |" for row in frame.itertuples(index=False))]


def _ok(frame: pd.DataFrame) -> pd.Series:
    """The runs that succeeded with a valid solution."""
    return frame["success"].astype(str).str.lower().eq("true") & frame["valid"].astype(str).str.lower().eq("true")


def polish_figure(lines: list[str], data: Path, figures: Path) -> None:
    """Plain against polished runs, task by task, as gaps to the best known (table and plot)."""
    snapshot = SNAPSHOTS["polish"]
    lines += ["## The polish stage, task by task", ""]
    runs = _read(snapshot.path(data), lines)
    best = _read(BEST_KNOWN, lines) if runs is not None else None
    if runs is None or best is None:
        return
    lines += [_provenance(runs, snapshot.made_by, "docs/data/polish.csv") + " Best known: `studies/best_known.csv` "
              "(every valid run of this project, these included).", ""]
    ok = runs[_ok(runs)]
    best = best.set_index(["task_id", "space", "robot"])["best_cost_s"]
    robot = ok["robot"].astype(str).replace("", "modular")  # the table's name of the bundled robot
    key = [(t, s, r) for t, s, r in zip(ok["task_id"].astype(str), ok["space"].astype(str), robot)]
    ok = ok.assign(best_known=[best.get(k, float("nan")) for k in key])
    pairs = ok.pivot_table(index=["task_id", "optimizer", "seed"], columns="label", values="best_cost")
    pairs = pairs.reindex(columns=["plain", "polished"]).dropna()
    known = ok.groupby("task_id")["best_known"].first().reindex(pairs.index.get_level_values("task_id"))
    gaps = 100.0 * (pairs.div(known.to_numpy(), axis=0) - 1.0)  # NaN for a task without a best known
    rows = []
    for name, group in [*pairs.groupby(level="optimizer"), ("all", pairs)]:
        gap = gaps.loc[group.index]
        rows.append({"optimizer": name, "pairs": len(group),
                     "polished better": int((group["polished"] < group["plain"]).sum()),
                     "equal": int((group["polished"] == group["plain"]).sum()),
                     "worse": int((group["polished"] > group["plain"]).sum()),
                     "median gap plain [%]": _pct(gap["plain"].median()),
                     "median gap polished [%]": _pct(gap["polished"].median()),
                     "p90 gap plain [%]": _pct(gap["plain"].quantile(0.9)),
                     "p90 gap polished [%]": _pct(gap["polished"].quantile(0.9))})
    tasks = pairs.index.get_level_values("task_id").nunique()
    lines += [f"Pairs: the same task and optimizer, both runs successful and valid ({len(pairs)} pairs on {tasks} "
              f"tasks; {len(runs)} runs in all, {int((~_ok(runs)).sum())} without a valid success). Gap: "
              "the run's best cycle time over the best known, minus 1.", ""]
    lines += _table(pd.DataFrame(rows)) + [""]
    figures.mkdir(parents=True, exist_ok=True)
    robots = "the bundled modular robot" if set(runs["robot"].astype(str)) == {""} else "robot " + _robot(runs["robot"])
    shares = " against ".join(f"{s:g}" for s in sorted(set(runs["polish"]), reverse=True))
    budgets = ", ".join(f"{b:g}" for b in sorted(set(runs["budget_s"])))
    caption = f"polish share {shares}, {budgets} s CPU\ncode {', '.join(_codes(runs))}; {robots}; {_dates(runs)}"
    _polish_plot(gaps.dropna(), caption, figures / "polish_gaps.png")
    lines += ["![Gap to the best known of each pair: plain run (x) against polished run (y)](figures/polish_gaps.png)",
              ""]


def _pct(value: float) -> str:
    """A percentage with one decimal, or n/a."""
    return "n/a" if pd.isna(value) else f"{value:.1f}"


def _polish_plot(gaps: pd.DataFrame, caption: str, path: Path) -> None:
    """Scatter of each pair's gap to the best known, plain (x) against polished (y) [%], one colour per optimizer,
    titled with ``caption`` (code version, robot, date)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(5.5, 4.5), dpi=100)
    for name, group in gaps.groupby(level="optimizer"):
        ax.scatter(group["plain"], group["polished"], label=name, s=24)
    top = max([1.0, *(1.05 * gaps.max()).dropna()])
    ax.plot([0, top], [0, top], color="grey", linewidth=0.8, label="equal")
    ax.set_xlim(-0.5, top)
    ax.set_ylim(-0.5, top)
    ax.set_xlabel("gap to the best known, plain run [%]")
    ax.set_ylabel("gap to the best known, polished run [%]")
    ax.legend()
    ax.set_title(caption, fontsize=9)
    fig.tight_layout()
    fig.savefig(path, metadata={"Software": None})
    plt.close(fig)


def closed_form_ik_figure(lines: list[str], data: Path) -> None:
    """The same bench before and after closed-form IK: tasks solved, mean best, evaluations in the budget."""
    before_after_figure(lines, data, "closed_form_ik", "What closed-form IK buys in a 60 s run")


def fast_evaluation_figure(lines: list[str], data: Path) -> None:
    """The same bench before closed-form IK and with the landed code (closed form, collision screen, twin
    edges): what the cheaper evaluation buys."""
    before_after_figure(lines, data, "fast_evaluation", "What the faster evaluation buys in a 60 s run")


def before_after_figure(lines: list[str], data: Path, name: str, title: str) -> None:
    """A snapshot of one bench run by two codes (labels ``before``, ``after``): tasks solved, mean best and
    evaluations in the budget over the tasks both solved, per optimizer."""
    snapshot = SNAPSHOTS[name]
    lines += [f"## {title}", ""]
    runs = _read(snapshot.path(data), lines)
    if runs is None:
        return
    unrecorded = bool((runs.loc[runs["label"] == "before", "code"] == "not recorded").all())
    lines += [_provenance(runs, snapshot.made_by, f"docs/data/{name}.csv")
              + (" The code before recorded no version in its runs." if unrecorded else ""), ""]
    ok = runs.assign(ok=_ok(runs))
    both = ok.groupby("task_id")["ok"].transform("all")
    rows = []
    for (optimizer, label), group in ok.groupby(["optimizer", "label"], sort=False):
        solved = group[both[group.index]]
        codes = ", ".join(sorted(set(group["code"])))
        rows.append({"optimizer": optimizer, "code": f"{label} ({codes})", "tasks": group["task_id"].nunique(),
                     "solved": int(group["ok"].sum()), "solved by both codes": solved["task_id"].nunique(),
                     "mean best over those [s]": f"{solved['best_cost'].mean():.3f}",
                     "evaluations over those": int(solved["n_evals"].sum())})
    rows.sort(key=lambda r: (r["optimizer"], not r["code"].startswith("before")))
    lines += ["Solved: a valid success. Mean best and evaluations over the tasks solved by every run of both codes.",
              ""] + _table(pd.DataFrame(rows)) + [""]


def _finished_dates(data: Path) -> dict[str, str]:
    """The day each run of the snapshots in ``data`` finished, by run id."""
    days: dict[str, str] = {}
    for snapshot in SNAPSHOTS.values():
        if snapshot.path(data).is_file():
            runs = pd.read_csv(snapshot.path(data), dtype=str, keep_default_na=False)
            days.update(zip(runs["run_id"], runs["finished"].str[:10]))
    return days


def best_known_figure(lines: list[str], data: Path) -> None:
    """The best-known table as it stands: per task, the best cycle time and the run that found it."""
    lines += ["## The best known", ""]
    best = _read(BEST_KNOWN, lines)
    if best is None:
        return
    robots = ", ".join("the bundled modular robot" if r == "modular" else f"`{r}`" for r in sorted(set(best["robot"])))
    lines += [f"From `studies/best_known.csv` ({len(best)} tasks; robot: {robots}), made by `studies/best_known.py "
              "FOLDER... --out TABLE.csv` over this project's result folders. Each row's code is the commit of the "
              "run that found the best; its date the day that run finished, where a snapshot of `docs/data/` "
              "holds the run (a `solve` folder's run records none).", ""]
    days = _finished_dates(data)
    table = pd.DataFrame({
        "task": best["task_id"].str.replace("Whitman2020/with_torque/variable_base_xyz_any_rot/", "", regex=False)
                               .str.replace("/variable_base_xyz_any_rot/", " ", regex=False),
        "space": best["space"], "order": best["goal_order"], "best [s]": best["best_cost_s"].map("{:.2f}".format),
        "optimizer": best["optimizer"], "budget [s]": best["budget_s"].map("{:g}".format),
        "polish": best["polish"].map("{:g}".format), "runs": best["runs"],
        "code": best["code"].map(lambda c: f"`{str(c).rsplit('@', 1)[-1].strip()[:7]}`"),
        "date": best["run"].map(lambda r: days.get(str(r), "not recorded"))})
    lines += _table(table) + [""]


def write_page(page: Path, data: Path = DATA) -> Path:
    """Write the results page (and its plots, in ``figures/`` beside it) from the snapshots in ``data`` and the
    best-known table; return its path."""
    lines = ["# Results", "",
             "Generated by `python studies/results_page.py` from the result CSVs named under each figure; do not "
             "edit by hand. The figures measured without a CSV in the repository are on [measured](measured.md), "
             "each with its source.", ""]
    polish_figure(lines, data, page.parent / "figures")
    closed_form_ik_figure(lines, data)
    fast_evaluation_figure(lines, data)
    best_known_figure(lines, data)
    page.parent.mkdir(parents=True, exist_ok=True)
    page.write_text("\n".join(lines).rstrip() + "\n")
    return page


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--collect", type=Path, metavar="OUT",
                        help="first refresh docs/data/ from the bench folders under OUT (e.g. out)")
    parser.add_argument("--data", type=Path, default=DATA,
                        help=f"the folder of the snapshot CSVs (default {_shown(DATA)})")
    parser.add_argument("--page", type=Path, default=PAGE, help=f"the page to write (default {_shown(PAGE)})")
    args = parser.parse_args(argv)
    if args.collect is not None:
        for snapshot in SNAPSHOTS.values():
            collect(snapshot, args.collect, args.data)
    print(f"results_page: wrote {_shown(write_page(args.page, args.data))}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
