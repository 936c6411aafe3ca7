"""The report page of one ``drake-bpo solve``: one self-contained HTML file to show (or send) to a customer.

:func:`write_report` reads a solve output folder — ``run.json``, ``solution.json`` (the best placement),
``solution_2.json`` … (the alternatives, when run.json lists ``placements``) and ``trace.csv`` — and
the task file that run.json names, and writes ``report.html`` (``drake-bpo view FOLDER``):

1. a header: task, optimizer, space, budget, seed, objective, date, drake_bpo version;
2. the 3D scene: Meshcat's static page (as :meth:`~drake_bpo.views.viz.Viewer.static_html` makes it) with the
   best placement's trajectory animated and every other placement as a translucent ghost of the
   robot's pedestal with a pin, in its rank's colour (Meshcat path ``/drake_bpo/ghost_bases/rank_<r>``);
3. the table of the placements (:data:`COLUMNS`): rank, cycle time, gap to the best, base pose, the
   validator's verdict and the robustness to mounting error;
4. the convergence plot: the best cycle time over CPU time from ``trace.csv``, every evaluation marked
   (failures in a strip above), the first success and the placements' evaluations labelled;
5. what robustness means here, with the error bounds run.json states.

Self-contained: nothing is loaded from anywhere when the page is viewed. The Meshcat page, which
inlines its JavaScript and holds every scene object as a ``data:`` URI, is the ``srcdoc`` of an
``<iframe>`` (HTML-escaped); the plot is inline SVG; the style is one ``<style>`` element; the page has
no script of its own.

A folder written before solve knew alternatives (no ``placements`` in run.json) gives a one-row table
from ``best_cost_s``, ``best_eval``, ``valid`` and the base pose of ``solution.json``.

Units: lengths in m, times in s (cycle times and gaps with 3 decimals), rotations in degrees on the page
(an axis-angle vector, as run.json's ``base_rotvec_rad`` in rad).
"""

from __future__ import annotations

import html
import io
import math
import re
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from drake_bpo import __version__
from drake_bpo.errors import InputError
from drake_bpo.model.jsonio import (Source, expect_dict, expect_list, expect_number, expect_str, expect_str_list,
                              expect_vector, get, join, read_json_file)
from drake_bpo.run.placements import Placement
from drake_bpo.model.solution import Solution, load_solution
from drake_bpo.model.space import pose_from_xyz_rotvec, rotation_to_rotvec
from drake_bpo.model.task import Task, load_task
from drake_bpo.run.task_run import read_trace
from drake_bpo.model.urdf_robot import load_robot
from drake_bpo.views.viz import Viewer, check_solution, new_meshcat, write_page

# matplotlib is imported inside convergence_svg, the one function that needs it

REPORT_FILE = "report.html"
#: the colours of the ghost bases of ranks 2, 3, … (cycled), RGB; the robot itself stands at rank 1
GHOST_COLORS = ((0.6, 0.3, 0.85), (0.95, 0.7, 0.1), (0.1, 0.7, 0.75), (0.55, 0.35, 0.2), (0.45, 0.6, 0.15))
GHOST_ALPHA = 0.45
#: the table's columns: key (each cell's ``data-key``), heading; ``score_s`` only for the robust
#: objective, ``base_rotvec_deg`` only when some placement is rotated
COLUMNS = (
    ("rank", "rank"),
    ("shown_as", "in the scene"),
    ("cost_s", "cycle time [s]"),
    ("score_s", "robust score [s]"),
    ("gap_s", "gap to best [s]"),
    ("gap_pct", "gap to best [%]"),
    ("base_xyz_m", "base position x, y, z [m]"),
    ("base_rotvec_deg", "base rotation rx, ry, rz [deg]"),
    ("valid", "valid"),
    ("feasible", "feasible"),
    ("cost_median_s", "median [s]"),
    ("cost_p90_s", "p90 [s]"),
    ("cost_worst_s", "worst [s]"),
    ("unchanged", "unchanged trajectory survives"),
    ("solution", "solution file"),
)
#: the columns under the heading "under mounting error"
ROBUSTNESS_COLUMNS = ("feasible", "cost_median_s", "cost_p90_s", "cost_worst_s", "unchanged")
NOT_EVALUATED = "–"


# ---- what the folder holds --------------------------------------------------------------------------------
@dataclass
class SolveFolder:
    """Everything the page shows, read and checked: the run record, its placements (rank order), the
    trace rows (``eval``, ``cpu_time`` [s], ``cost`` [s], ``success``), the task and the best solution."""

    folder: Path
    run: dict
    placements: list[Placement]
    trace: list[dict]
    task: Task
    best: Solution


def read_solve_folder(folder: str | Path, *, task: Task | str | Path | None = None) -> SolveFolder:
    """Read a ``drake-bpo solve`` output folder; ``task`` (a Task or task file) instead of run.json's
    ``task_file``.

    Raises:
        InputError: naming the file and the field: no such folder, no or malformed run.json, a run
            without success, a missing or unreadable task or solution file, a malformed trace.csv or one
            with fewer rows than run.json's ``evaluations``.
    """
    folder = Path(folder)
    if not folder.is_dir():
        raise InputError(folder, "", "no such folder (expected the output folder of drake-bpo solve)")
    run_json = folder / "run.json"
    if not run_json.is_file():
        raise InputError(run_json, "", "no run.json: not the output folder of drake-bpo solve")
    run = read_json_file(run_json, InputError)
    if not isinstance(run, dict):
        raise InputError(run_json, "", "expected a JSON object")
    if run.get("success") is not True:
        raise InputError(run_json, "success", "the run found no feasible base pose: there is no placement to show")
    task = _task(task, run, run_json, folder)
    if "placements" in run:
        placements = _placements(run["placements"], run_json, folder)
    else:
        placements = None
    best_file = folder / (placements[0].solution if placements else "solution.json")
    best = load_solution(best_file)
    check_solution(task, best, best_file)
    if placements is None:
        placements = [_single_placement(run, run_json, best)]
    trace = read_trace(folder / "trace.csv")
    counted = run.get("evaluations")
    if not trace or (isinstance(counted, int) and len(trace) < counted):
        raise InputError(folder / "trace.csv", "", f"{len(trace)} evaluation rows, but run.json counts "
                                                   f"{counted if isinstance(counted, int) else 'at least one'}: "
                                                   "the file is cut short")
    return SolveFolder(folder, run, placements, trace, task, best)


def _task(task: Task | str | Path | None, run: dict, run_json: Path, folder: Path) -> Task:
    """The task given, or the one run.json's ``task_file`` names (relative: to the working folder, else
    to the run folder); InputError naming run.json's field when there is none, or another task."""
    if task is None:
        name = run.get("task_file")
        if not isinstance(name, str) or not name:
            raise InputError(run_json, "task_file", "missing: pass the task file")
        path = next((p for p in (Path(name), folder / name) if p.is_file()), None)
        if path is None:
            raise InputError(run_json, "task_file", f"no such task file {name!r} (moved?): pass the task file")
        task = path
    if not isinstance(task, Task):
        task = load_task(task)
    if run.get("task", task.id) != task.id:
        raise InputError(run_json, "task", f"the run is for task {run['task']!r}, but {task.path} is task {task.id!r}")
    return task


def _placements(value: Any, run_json: Path, folder: Path) -> list[Placement]:
    """run.json's ``placements``, checked: a non-empty list in rank order 1, 2, …, each with its solution
    file in the folder."""
    src = Source(str(run_json), InputError)
    out = []
    for i, item in enumerate(expect_list(value, "placements", src, min_length=1)):
        path = join("placements", i)
        d = expect_dict(item, path, src)

        def number(key: str, default: float | None = None, d=d, path=path) -> float | None:
            """``d[key]`` as a float; ``default`` when it is missing or null."""
            return default if d.get(key) is None else expect_number(d[key], join(path, key), src)

        rank = number("rank", default=i + 1)
        if rank != i + 1:
            src.fail(join(path, "rank"), f"expected rank {i + 1} (placements are listed best first), got {rank:g}")
        cost = expect_number(get(d, "cost_s", path, src), join(path, "cost_s"), src, positive=True)
        solution = expect_str(get(d, "solution", path, src), join(path, "solution"), src, nonempty=True)
        if not (folder / solution).is_file():
            src.fail(join(path, "solution"), f"no such file {folder / solution}")
        valid = get(d, "valid", path, src, None)
        if valid is not None and not isinstance(valid, bool):
            src.fail(join(path, "valid"), "expected true or false")
        robustness = get(d, "robustness", path, src, None)
        if robustness is not None:
            expect_dict(robustness, join(path, "robustness"), src)
        best = out[0].cost_s if out else cost
        gap = number("gap_s", default=cost - best)
        xyz = expect_vector(get(d, "base_xyz_m", path, src), join(path, "base_xyz_m"), src, length=3).tolist()
        rotvec = expect_vector(get(d, "base_rotvec_rad", path, src, [0.0, 0.0, 0.0]),
                               join(path, "base_rotvec_rad"), src, length=3).tolist()
        out.append(Placement(
            rank=i + 1, cost_s=cost, score_s=number("score_s"),
            eval=None if number("eval") is None else int(number("eval")),
            base_params=list(d.get("base_params") or xyz + rotvec), base_xyz_m=xyz, base_rotvec_rad=rotvec,
            gap_s=gap, gap_pct=number("gap_pct", default=100.0 * gap / best),
            solution=solution, valid=valid,
            invalid_reasons=expect_str_list(get(d, "invalid_reasons", path, src, []), join(path, "invalid_reasons"),
                                            src),
            robustness=robustness))
    return out


def _single_placement(run: dict, run_json: Path, best: Solution) -> Placement:
    """The one placement of a run.json without ``placements``: its best, at solution.json's base."""
    src = Source(str(run_json), InputError)
    cost = expect_number(get(run, "best_cost_s", "", src), "best_cost_s", src, positive=True)
    evaluation = run.get("best_eval")
    valid = run.get("valid")
    xyz, rotvec = best.X_WB.translation().tolist(), rotation_to_rotvec(best.X_WB.rotation()).tolist()
    return Placement(rank=1, cost_s=cost, score_s=None, eval=evaluation if isinstance(evaluation, int) else None,
                     base_params=list(run.get("base_params") or xyz + rotvec), base_xyz_m=xyz, base_rotvec_rad=rotvec,
                     gap_s=0.0, gap_pct=0.0, solution="solution.json",
                     valid=valid if isinstance(valid, bool) else None,
                     invalid_reasons=[str(r) for r in run.get("invalid_reasons") or []])


# ---- the page ---------------------------------------------------------------------------------------------
def write_report(folder: str | Path, path: str | Path | None = None, *, task: Task | str | Path | None = None,
                 port: int | None = 0) -> Path:
    """Write the report page of a solve output folder (default ``FOLDER/report.html``); returns its path.

    Args:
        folder: the output folder of ``drake-bpo solve``.
        path: where to write the page.
        task: the task (a Task or task file) instead of the one run.json's ``task_file`` names.
        port: the port of the Meshcat that makes the scene (default any free one; nothing is served
            from it once the page is written).

    Raises:
        InputError: see :func:`read_solve_folder`; or when the page cannot be written.
    """
    data = read_solve_folder(folder, task=task)
    path = Path(path) if path is not None else data.folder / REPORT_FILE
    return write_page(path, report_html(data, scene=scene_html(data, port=port)))


def ghost_rgba(rank: int) -> tuple[float, float, float, float]:
    """The colour of rank ``rank``'s ghost base (rank >= 2), RGBA."""
    return (*GHOST_COLORS[(rank - 2) % len(GHOST_COLORS)], GHOST_ALPHA)


def ghost_label(rank: int) -> str:
    """The Meshcat path element of rank ``rank``'s ghost base (under ``/drake_bpo/ghost_bases``)."""
    return f"rank_{rank}"


def scene_html(data: SolveFolder, *, port: int | None = 0) -> str:
    """Meshcat's static page: the task, the best placement's trajectory animated, the other placements
    as ghost bases."""
    robot = None
    if data.run.get("robot"):  # a URDF robot: run.json holds the arguments it was loaded with
        robot = load_robot(**data.run["robot"])
    viewer = Viewer(data.task, meshcat=new_meshcat(port, quiet=True), spec=robot)
    viewer.show_solution(data.best, file=data.folder / data.placements[0].solution)
    for p in data.placements[1:]:
        viewer.show_ghost_base(pose_from_xyz_rotvec([*p.base_xyz_m, *p.base_rotvec_rad]), ghost_label(p.rank), ghost_rgba(p.rank))
    return viewer.meshcat.StaticHtml()


def report_html(data: SolveFolder, *, scene: str) -> str:
    """The whole page, with ``scene`` (a complete HTML document) in its iframe."""
    run = data.run
    title = f"Base placement for {data.task.id}"
    return "\n".join([
        "<!DOCTYPE html>",
        '<html lang="en"><head><meta charset="utf-8">',
        '<meta name="viewport" content="width=device-width, initial-scale=1">',
        f"<title>{_e(title)}</title>",
        f"<style>{STYLE}</style>",
        "</head><body>",
        f'<header><h1>{_e(title)}</h1>{_header_facts(data, __version__)}</header>',
        '<section id="scene"><h2>The cell in 3D</h2>',
        f'<iframe id="scene-frame" title="3D scene (Meshcat)" srcdoc="{html.escape(scene, quote=True)}"></iframe>',
        f'<p class="note">{_scene_note(data)}</p></section>',
        '<section id="placements"><h2>Placements</h2>',
        _table(data.placements, run.get("objective", "plain")),
        _table_notes(data.placements, run),
        "</section>",
        '<section id="convergence"><h2>How the search converged</h2>',
        f'<figure>{convergence_svg(data.trace, data.placements, run)}',
        f"<figcaption>{_convergence_caption(data)}</figcaption></figure></section>",
        '<section id="robustness"><h2>Robustness to mounting error</h2>',
        f"{_robustness_text(data.placements)}</section>",
        f'<footer>Made by drake_bpo {_e(__version__)} from {_e(data.folder.name)}/run.json, trace.csv and the '
        f"solution files; every number comes from those files.</footer>",
        "</body></html>",
        ""])


STYLE = """
body{font-family:system-ui,-apple-system,"Segoe UI",Roboto,sans-serif;margin:0 auto;max-width:1200px;padding:8px 16px;
color:#222;background:#fff}
h1{font-size:1.35em;margin:4px 0}h2{font-size:1.1em;margin:18px 0 6px}
.facts{display:flex;flex-wrap:wrap;gap:2px 18px;margin:4px 0;font-size:.9em}.facts b{color:#666;font-weight:normal}
#scene-frame{width:100%;height:520px;border:1px solid #ccc;display:block}
.wide{overflow-x:auto}.nowrap{white-space:nowrap}table{border-collapse:collapse;font-size:.85em}
th,td{border:1px solid #ccc;padding:2px 5px}
th{background:#f2f2f2;font-weight:600}td.num{text-align:right;font-variant-numeric:tabular-nums;white-space:nowrap}
tr.invalid td{background:#fff0f0}.swatch{display:inline-block;width:.9em;height:.9em;border:1px solid #888;
vertical-align:middle;margin-right:4px}.note,figcaption,footer{font-size:.85em;color:#555}
figure{margin:0}figure svg{max-width:100%;height:auto}footer{margin:20px 0 8px}
"""


def _e(text: Any) -> str:
    return html.escape(str(text), quote=True)


def _header_facts(data: SolveFolder, version: str) -> str:
    run = data.run
    budget = run.get("budget_s")
    cpu = run.get("cpu_s")
    facts = [
        ("task", f"{data.task.id} ({Path(data.task.path).name})"),
        ("optimizer", run.get("optimizer", "?")),
        ("space", run.get("space", "?")),
        ("budget", f"{budget:g} s CPU" if isinstance(budget, (int, float)) else "?"),
        ("seed", run.get("seed", "?")),
        ("objective", run.get("objective", "plain")),
        ("evaluations", f"{run.get('evaluations', len(data.trace))}"
                        + (f" in {cpu:.1f} s CPU" if isinstance(cpu, (int, float)) else "")),
        ("goal order", run.get("goal_order", "task")),
        ("date", run.get("date") or data.best.date),
        ("drake_bpo", run.get("drake_bpo_version") or version),
    ]
    top = run.get("top")
    if isinstance(top, dict):
        facts.append(("alternatives", f"{top.get('found', len(data.placements))} found of {top.get('k', '?')} "
                                      f"asked, at least {_g(top.get('distance_m'))} m or {_g(top.get('angle_deg'))}° "
                                      "apart"))
    return '<p class="facts">' + " ".join(f"<span><b>{_e(k)}</b> {_e(v)}</span>" for k, v in facts) + "</p>"


def _g(x: Any) -> str:
    return f"{x:g}" if isinstance(x, (int, float)) and not isinstance(x, bool) else "?"


def _scene_note(data: SolveFolder) -> str:
    n = len(data.placements)
    text = (f"The robot stands at the best placement (rank 1, {data.placements[0].cost_s:.3f} s) and plays its cycle "
            "in a loop (Open Controls → Animation pauses and scrubs it; drag to turn, scroll to zoom). Green "
            "box: where the base may be placed; triads: the goals; magenta: the tool's path.")
    if n > 1:
        text += (f" Ranks 2 to {n}: a translucent ghost of the pedestal with a pin, in the colour of the table "
                 "(scene tree: drake_bpo → ghost_bases → rank_2, …).")
    return _e(text)


def _fmt_s(x: Any) -> str:
    """A time [s] with 3 decimals; – when not given."""
    return NOT_EVALUATED if x is None else f"{float(x):.3f}"


def _share(count: Any, total: Any, share: Any) -> str:
    if count is None or total is None:
        return NOT_EVALUATED
    share = share if share is not None else (count / total if total else 0.0)
    return f"{int(count)}/{int(total)} ({100.0 * float(share):.0f}%)"


def _cells(p: Placement) -> dict[str, tuple[str, bool]]:
    """The table cells of one placement: key → (HTML, numeric)."""
    r = p.robustness or {}
    if p.rank == 1:
        shown = "robot"
    else:
        rgb = ", ".join(f"{round(255 * c)}" for c in ghost_rgba(p.rank)[:3])
        shown = f'<span class="swatch" style="background:rgb({rgb})"></span>ghost'
    unchanged = _share(r.get("unchanged_survived"), r.get("samples"), r.get("unchanged_share"))
    failures = r.get("unchanged_failures") or {}
    if failures and unchanged != NOT_EVALUATED:
        unchanged += "<br><small>" + _e(", ".join(f"{k} {v}" for k, v in failures.items())) + "</small>"
    if r.get("unchanged_goal_miss_median_mm") is not None and unchanged != NOT_EVALUATED:
        unchanged += (f"<br><small>tool off the goals by {r['unchanged_goal_miss_median_mm']:.1f} mm median, "
                      f"{r['unchanged_goal_miss_worst_mm']:.1f} mm worst</small>")
    return {
        "rank": (str(p.rank), True),
        "shown_as": (f'<span class="nowrap">{shown}</span>', False),
        "cost_s": (_fmt_s(p.cost_s), True),
        "score_s": (_fmt_s(p.score_s), True),
        "gap_s": (_fmt_s(p.gap_s), True),
        "gap_pct": (f"{p.gap_pct:.1f}", True),
        "base_xyz_m": (", ".join(f"{v:.3f}" for v in p.base_xyz_m), True),
        "base_rotvec_deg": (", ".join(f"{math.degrees(v):.1f}" for v in p.base_rotvec_rad), True),
        "valid": ({True: "yes", False: "NO", None: NOT_EVALUATED}[p.valid], False),
        "feasible": (_share(r.get("feasible"), r.get("samples"), r.get("feasible_share")), True),
        "cost_median_s": (_fmt_s(r.get("cost_median_s")), True),
        "cost_p90_s": (_fmt_s(r.get("cost_p90_s")), True),
        "cost_worst_s": (_fmt_s(r.get("cost_worst_s")), True),
        "unchanged": (unchanged, True),
        "solution": (_e(p.solution), False),
    }


def table_columns(placements: list[Placement], objective: str) -> list[tuple[str, str]]:
    """The columns the table shows (see :data:`COLUMNS`)."""
    skip = set()
    if objective != "robust":
        skip.add("score_s")
    if not any(p.rotated for p in placements):
        skip.add("base_rotvec_deg")
    return [(k, h) for k, h in COLUMNS if k not in skip]


def _table(placements: list[Placement], objective: str) -> str:
    columns = table_columns(placements, objective)
    top, below = [], []  # two heading rows: the robustness columns grouped under one heading
    for k, h in columns:
        if k not in ROBUSTNESS_COLUMNS:
            top.append(f'<th rowspan="2" data-key="{k}">{_e(h)}</th>')
            continue
        if not below:
            top.append(f'<th colspan="{sum(c in ROBUSTNESS_COLUMNS for c, _ in columns)}">under mounting error</th>')
        below.append(f'<th data-key="{k}">{_e(h)}</th>')
    head = f"<tr>{''.join(top)}</tr><tr>{''.join(below)}</tr>"
    rows = []
    for p in placements:
        cells = _cells(p)
        tds = "".join(f'<td data-key="{k}"{" class=num" if cells[k][1] else ""}>{cells[k][0]}</td>' for k, _ in columns)
        cls = ' class="invalid"' if p.valid is False else ""
        rows.append(f'<tr data-rank="{p.rank}"{cls}>{tds}</tr>')
    return (f'<div class="wide"><table id="placements-table"><thead>{head}</thead><tbody>{"".join(rows)}</tbody>'
            "</table></div>")


def _table_notes(placements: list[Placement], run: dict) -> str:
    notes = []
    if run.get("objective") == "robust":
        notes.append("Ranked by the robust score, which weighs the cycle time under mounting error; the plain cycle "
                     "time is shown beside it.")
    else:
        notes.append("Ranked by cycle time.")
    rotation = ("; base rotation: an axis-angle vector" if any(p.rotated for p in placements)
                else "; every base keeps the world's orientation")
    notes.append("Gap to best: this placement's cycle time minus rank 1's. Base position: the base frame's origin "
                 f"in the task's world frame{rotation}.")
    notes.append(f"{NOT_EVALUATED}: not evaluated. Valid: the independent validator's verdict on the solution file.")
    out = "".join(f"<p class=note>{_e(n)}</p>" for n in notes)
    for p in placements:
        if p.valid is False:
            reasons = "".join(f"<li>{_e(r)}</li>" for r in p.invalid_reasons) or "<li>(no reason given)</li>"
            out += f'<p class=note>Rank {p.rank} is not valid:</p><ul class=note>{reasons}</ul>'
    return out


# ---- the convergence plot ---------------------------------------------------------------------------------
def convergence_svg(trace: list[dict], placements: list[Placement], run: dict) -> str:
    """The best cycle time so far over CPU time [s], as an inline ``<svg>`` element: successful
    evaluations as dots, failed ones as ticks in a strip above, the first success starred, each
    placement's evaluation labelled with its rank and the polish stage (``phase`` "polish", see
    ``drake_bpo.optimizers.polish``) shaded from its first evaluation on."""
    import matplotlib
    from matplotlib.backends.backend_svg import FigureCanvasSVG
    from matplotlib.figure import Figure

    cpu = np.array([r["cpu_time"] for r in trace], dtype=float)
    cost = np.array([r["cost"] for r in trace], dtype=float)
    ok = np.array([r["success"] for r in trace], dtype=bool)
    with matplotlib.rc_context({"svg.hashsalt": "drake_bpo", "svg.fonttype": "path"}):
        fig = Figure(figsize=(9.0, 4.0), dpi=100, layout="constrained")
        FigureCanvasSVG(fig)
        ax = fig.subplots()
        t_end = max(float(run.get("cpu_s") or 0.0), float(cpu.max()) if cpu.size else 0.0)
        polish = next((i for i, r in enumerate(trace) if r.get("phase") == "polish"), None)
        if polish is not None:
            start = float(cpu[polish - 1]) if polish > 0 else 0.0  # the stage starts after the search's last
            ax.axvspan(start, t_end, color="#48c", alpha=0.12, lw=0,
                       label=f"polish stage (from {start:.1f} s CPU, evaluation {polish + 1})")
        if ok.any():
            lo, hi = float(cost[ok].min()), float(cost[ok].max())
            span = max(hi - lo, 0.05 * hi, 0.1)
            strip = hi + 0.25 * span
            ax.set_ylim(lo - 0.15 * span, strip + 0.12 * span)
            best = np.minimum.accumulate(np.where(ok, cost, np.inf))
            first = int(np.argmax(ok))
            ts = np.append(cpu[first:], t_end)
            ax.step(ts, np.append(best[first:], best[-1]), where="post", color="0.1", lw=1.8, label="best so far")
            ax.plot(cpu[ok], cost[ok], "o", ms=3, color="0.55", alpha=0.7, label="successful evaluation")
            ax.plot(cpu[first], cost[first], "*", ms=13, color="#2a7", markeredgecolor="0.1", zorder=5,
                    label=f"first success ({cpu[first]:.2f} s CPU)")
            ticks = [t for t in ax.get_yticks() if lo - 0.15 * span <= t <= hi + 0.06 * span]
            if (~ok).any():
                ax.plot(cpu[~ok], np.full((~ok).sum(), strip), "|", ms=8, color="#c33", alpha=0.6,
                        label=f"failed evaluation (its cost {cost[~ok].max():g} s is off the scale)")
                ax.axhline(hi + 0.12 * span, color="0.75", lw=0.8, ls=":")
                ax.set_yticks(ticks + [strip], [f"{t:g}" for t in ticks] + ["failed"])
            else:
                ax.set_yticks(ticks)
            by_eval = {r["eval"]: i for i, r in enumerate(trace)}
            for p in placements:
                i = by_eval.get(p.eval)
                if i is None:
                    continue
                color = "0.1" if p.rank == 1 else ghost_rgba(p.rank)[:3]
                ax.plot(cpu[i], cost[i], "o", ms=9, mfc="none", mec=color, mew=1.8, zorder=6)
                ax.annotate(str(p.rank), (cpu[i], cost[i]), xytext=(5, 5), textcoords="offset points",
                            fontsize=8, color=color)
        ax.set_xlim(0.0, t_end * 1.02 if t_end > 0 else 1.0)
        ax.set_xlabel("CPU time [s]")
        ax.set_ylabel("cycle time [s]")
        ax.grid(True, alpha=0.3)
        if any(ax.get_legend_handles_labels()[1] for ax in fig.axes):  # else matplotlib warns
            fig.legend(fontsize=7, loc="outside lower center", ncol=4, frameon=False)
        buf = io.StringIO()
        fig.savefig(buf, format="svg", metadata={"Date": None})
    svg = buf.getvalue()
    svg = svg[svg.index("<svg"):]
    svg = re.sub(r"<metadata>.*?</metadata>", "", svg, flags=re.S)
    return svg.replace("<svg ", '<svg role="img" aria-label="convergence plot: best cycle time over CPU time" ', 1)


def _convergence_caption(data: SolveFolder) -> str:
    ok = [r for r in data.trace if r["success"]]
    polished = [r for r in data.trace if r.get("phase") == "polish"]
    text = (f"{len(data.trace)} evaluations, {len(ok)} of them successful. The line is the best cycle time found so "
            "far; circled and numbered: the evaluations that found the placements of the table.")
    if polished:
        at_switch = min((r["cost"] for r in data.trace if r["success"] and r.get("phase") != "polish"), default=None)
        final = min(r["cost"] for r in ok)
        text += (f" Shaded: the polish stage, {len(polished)} evaluations around the best base so far"
                 + (f" ({at_switch:.3f} s when it started, {final:.3f} s at the end)." if at_switch is not None else "."))
    return _e(text)


# ---- robustness in words ----------------------------------------------------------------------------------
def _robustness_text(placements: list[Placement]) -> str:
    records = [(p.rank, p.robustness) for p in placements if p.robustness]
    if not records:
        return ("<p>Not evaluated for this run: the cycle times above hold for a base mounted exactly where "
                "planned.</p>")
    settings: dict[tuple, list[int]] = {}
    for rank, r in records:
        key = (r.get("samples"), r.get("position_error_m"), r.get("angle_error_deg"), r.get("seed"),
               r.get("unchanged_margin_m"))
        settings.setdefault(key, []).append(rank)
    out = ["<p>A real robot is never bolted down exactly where it was planned. To see what a small mounting error "
           "does, placements were tried again at bases moved at random around the planned one:</p><ul>"]
    for (samples, dp, da, seed, margin), ranks in settings.items():
        which = "rank " + ", ".join(map(str, ranks))
        out.append(f"<li>{_e(which)}: {_e(samples)} bases, each moved by up to {_mm(dp)} in position and turned by "
                   f"up to {_e(_g(da))}° (random seed {_e(seed)}); the unchanged trajectory checked with a clearance "
                   f"margin of {_mm(margin)}.</li>")
    out.append("</ul><p><b>Feasible under mounting error</b>: at how many of the moved bases the planner still finds a "
               "collision-free cycle through every goal. <b>Cycle time under error</b>: the median, 90th percentile "
               "and worst cycle time of those re-planned cycles. <b>Unchanged trajectory survives</b>: at how many of "
               "them the trajectory planned for the exact base, run unchanged, still passes the check with that "
               "clearance margin; what failed otherwise is counted by kind under the count, and how far the tool of "
               "that unchanged trajectory ends up from the goals (the median and the worst over the moved bases of "
               "its largest miss) says how much re-teaching the cell would need. "
               f"{NOT_EVALUATED} under error: not evaluated, or no moved base was feasible.</p>")
    not_done = [p.rank for p in placements if not p.robustness]
    if not_done:
        out.append(f"<p>Not evaluated for rank {_e(', '.join(map(str, not_done)))} ({NOT_EVALUATED} in the table).</p>")
    return "".join(out)


def _mm(x: Any) -> str:
    """A length given in m, said in mm."""
    return _e(f"{1000.0 * x:g} mm") if isinstance(x, (int, float)) and not isinstance(x, bool) else "?"


# ---- the command line -------------------------------------------------------------------------------------
