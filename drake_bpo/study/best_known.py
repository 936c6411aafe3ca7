"""The best-known table: per task and space, the best cycle time any run has found, and every run's gap to it.

A single anytime run says how good its base is only against something: this module gathers every run it
is pointed at — benchmark results folders (``drake-bpo bench``: their ``index.csv``) and ``solve`` output
folders (their ``run.json``), searched recursively — and keeps, per task (its ``header.ID``) and
parameter space, the best *valid* successful run (the validator's verdict on its written solution;
failures and invalid solutions never count). The table (:func:`best_known`, one row per task and space)
names the run that found it: its folder, optimizer, budget [s], polish share, seed and the code version
(``drake_bpo`` and its git commit) it ran on. :func:`gaps` gives every run's relative gap to it,
``cost / best − 1`` (0 for the run that found it).

A task, space, goal order and robot make one key (:data:`KEY`): a run in ``xyz`` cannot reach a best
found by turning the base, nor a run in the file's goal order one found in another order, so each has its
own entry. ``drake-bpo solve --best-known FILE.csv`` prints the gap of its best base
to the table's entry (:func:`gap_line`); ``studies/best_known.py`` writes the table.

Everything is tidy pandas (one row per run); pandas is imported where used.
"""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any, Iterable

from drake_bpo.errors import InputError

#: what makes two runs comparable: the same task, space, goal order and robot
KEY = ("task_id", "space", "goal_order", "robot")
#: the columns of a run row (:func:`collect_runs`)
RUN_COLUMNS = ("task_id", "space", "goal_order", "robot", "success", "valid", "cost_s", "optimizer", "budget_s", "polish", "seed",
               "run", "folder", "code")
#: the columns of the best-known table (:func:`best_known`)
TABLE_COLUMNS = ("task_id", "space", "goal_order", "robot", "best_cost_s", "optimizer", "budget_s", "polish", "seed", "run", "folder",
                 "code", "runs")


def _code(versions: Any) -> str:
    """``drake_bpo <version> @ <commit>`` of a run's recorded versions ('' when none are recorded)."""
    if isinstance(versions, str):
        try:
            versions = json.loads(versions)
        except ValueError:
            return ""
    if not isinstance(versions, dict):
        return ""
    commit = versions.get("drake_bpo_commit")
    return f"drake_bpo {versions.get('drake_bpo')}" + (f" @ {commit[:12]}{'+dirty' if commit.endswith('+dirty') else ''}"
                                                      if commit else "")


def _config(config: Any) -> dict:
    if isinstance(config, str):
        try:
            config = json.loads(config)
        except ValueError:
            return {}
    return config if isinstance(config, dict) else {}


def _polish_share(config: dict) -> float:
    return float((config.get("polish") or {}).get("share", 0.0) or 0.0)


def _goal_order(config: dict, fallback: Any = "task") -> str:
    return str((config.get("solver") or {}).get("goal_order") or fallback)


def _robot(config: dict) -> str:
    """``modular`` (the study's modular robot, or its ``modules`` order), or the URDF file's name."""
    robot = config.get("robot") or {}
    if robot.get("urdf"):
        return Path(robot["urdf"]).name
    return "modular" + (f"({','.join(robot['modules'])})" if robot.get("modules") else "")


def _bench_rows(index: Path) -> list[dict]:
    import pandas as pd

    try:
        df = pd.read_csv(index)
    except (OSError, ValueError) as e:
        raise InputError(index, "", f"cannot read a benchmark index: {e}") from None
    missing = [c for c in ("task_id", "space", "success", "best_cost", "optimizer", "budget_s", "seed", "run_id")
               if c not in df.columns]
    if missing:
        raise InputError(index, missing[0], "column missing (not an index.csv of drake-bpo bench)")
    rows = []
    for r in df.to_dict("records"):
        config = _config(r.get("config"))
        rows.append({"task_id": r["task_id"], "space": r["space"],
                     "goal_order": _goal_order(config, r.get("goal_order") or "task"), "robot": _robot(config),
                     "success": _truth(r["success"]), "valid": _truth(r.get("valid")),
                     "cost_s": float(r["best_cost"]), "optimizer": r["optimizer"],
                     "budget_s": float(r["budget_s"]), "polish": _polish_share(config),
                     "seed": int(r["seed"]), "run": r["run_id"], "folder": str(index.parent),
                     "code": _code(r.get("versions"))})
    return rows


def _truth(value: Any) -> bool:
    if isinstance(value, str):
        return value.strip().lower() in ("true", "1")
    return bool(value) and not (isinstance(value, float) and math.isnan(value))


def _solve_row(run_json: Path) -> dict | None:
    try:
        data = json.loads(run_json.read_text(encoding="utf-8"))
    except (OSError, ValueError, UnicodeDecodeError) as e:
        raise InputError(run_json, "", f"cannot read a solve record: {e}") from None
    if not isinstance(data, dict) or "task" not in data or "space" not in data:
        return None  # another tool's run.json
    success = bool(data.get("success"))
    config = _config(data.get("config"))
    return {"task_id": data["task"], "space": data["space"],
            "goal_order": _goal_order(config, data.get("goal_order") or "task"), "robot": _robot(config),
            "success": success, "valid": bool(data.get("valid")),
            "cost_s": float(data.get("best_cost_s", math.inf)) if success else math.inf,
            "optimizer": data.get("optimizer", ""), "budget_s": float(data.get("budget_s", math.nan)),
            "polish": _polish_share(config), "seed": int(data.get("seed", 0)),
            "run": run_json.parent.name, "folder": str(run_json.parent), "code": _code(data.get("versions"))}


def collect_runs(paths: Iterable[str | Path]):
    """One row per run (:data:`RUN_COLUMNS`) of every benchmark results folder (``index.csv``) and solve
    folder (``run.json``) at or under ``paths``. ``cost_s`` is the run's best cycle time [s] (inf without
    a success). InputError naming a file that cannot be read, or a path that does not exist."""
    import pandas as pd

    rows: list[dict] = []
    for path in map(Path, paths):
        if not path.exists():
            raise InputError(path, "", "no such file or folder")
        files = [path] if path.is_file() else sorted(path.rglob("index.csv")) + sorted(path.rglob("run.json"))
        for f in files:
            if f.name == "index.csv":
                rows.extend(_bench_rows(f))
            elif f.name == "run.json" and (row := _solve_row(f)) is not None:
                rows.append(row)
    return pd.DataFrame(rows, columns=list(RUN_COLUMNS))


def best_known(runs):
    """The best-known table (:data:`TABLE_COLUMNS`, one row per :data:`KEY` that has a valid success):
    the lowest ``cost_s`` of the valid successful runs, the run that found it (the earliest of equals in
    ``runs``' order) and ``runs``, how many valid successes the entry is the best of."""
    import pandas as pd

    ok = runs[runs["success"] & runs["valid"] & runs["cost_s"].map(math.isfinite)]
    out = []
    for key, g in ok.groupby(list(KEY), sort=True):
        best = g.loc[g["cost_s"].idxmin()]
        out.append({**dict(zip(KEY, key)), "best_cost_s": float(best["cost_s"]),
                    **{c: best[c] for c in ("optimizer", "budget_s", "polish", "seed", "run", "folder", "code")},
                    "runs": len(g)})
    return pd.DataFrame(out, columns=list(TABLE_COLUMNS))


def gaps(runs, table):
    """``runs`` with ``best_known_s`` (the table's entry for the run's :data:`KEY`; NaN where there is
    none) and ``gap`` = cost_s / best_known_s − 1 (NaN for a run without a valid success: a failure has
    no gap, it is counted by the success rate)."""
    merged = runs.merge(table[[*KEY, "best_cost_s"]].rename(columns={"best_cost_s": "best_known_s"}),
                        on=list(KEY), how="left")
    ok = merged["success"] & merged["valid"]
    merged["gap"] = (merged["cost_s"] / merged["best_known_s"] - 1.0).where(ok)
    return merged


def read_table(path: str | Path):
    """A best-known table written by ``studies/best_known.py`` (CSV of :data:`TABLE_COLUMNS`); InputError
    naming the file and the missing column, or the line of a cycle time that is not a positive number."""
    import pandas as pd

    try:
        df = pd.read_csv(path)
    except (OSError, ValueError, UnicodeDecodeError) as e:
        raise InputError(path, "", f"cannot read a best-known table: {e}") from None
    for c in (*KEY, "best_cost_s"):
        if c not in df.columns:
            raise InputError(path, c, "column missing (not a best-known table)")
    cost = pd.to_numeric(df["best_cost_s"], errors="coerce")
    bad = ~(cost > 0) | ~cost.map(math.isfinite)
    if bad.any():
        row = int(bad.to_numpy().argmax())
        raise InputError(path, f"line {row + 2}: best_cost_s",
                         f"expected a positive cycle time in s, got {df['best_cost_s'].iloc[row]!r}")
    df["best_cost_s"] = cost
    return df


def key_of(config) -> tuple[str, str, str]:
    """(space, goal order, robot) of a :class:`~drake_bpo.run.run_config.RunConfig`, as the table keys them."""
    data = config.to_json()
    return data["space"], _goal_order(data), _robot(data)


def gap_line(table, task_id: str, config, cost_s: float) -> str:
    """The line ``solve --best-known`` prints for a run's best ``cost_s`` [s] on ``task_id`` with the run
    configuration ``config`` (its space, goal order and robot pick the table's entry)."""
    space, order, robot = key_of(config)
    rows = table[(table["task_id"] == task_id) & (table["space"] == space) & (table["goal_order"] == order)
                 & (table["robot"] == robot)]
    if rows.empty:
        return f"best known: the table has none for {task_id} in {space}, goal order {order}, robot {robot}"
    best = rows.loc[rows["best_cost_s"].idxmin()]  # a table joined from several holds a key more than once
    known = float(best["best_cost_s"])
    gap = cost_s / known - 1.0
    where = f"{best.get('optimizer', '?')}, {float(best.get('budget_s', math.nan)):g} s"
    if gap < 0:
        return f"best known {known:.3f} s ({where}): this run is {-gap:.1%} below it, a new best known"
    return f"best known {known:.3f} s ({where}): this run is {gap:.1%} above it"
