"""The report page of a solve folder (drake_bpo.views.report_page, ``drake-bpo view FOLDER``): built from a real
``drake-bpo solve --report`` run on the bundled example task (its own placements), and from a copy whose
``placements`` are rebuilt from real evaluations to cover what a short run may not give (a turned base,
a placement without robustness), then read back: self-contained, the table's numbers those of run.json,
the plot, the ghost bases, a folder of an older solve without placements, the errors, and the page as
headless Chromium renders it."""

from __future__ import annotations

import base64
import html
import json
import math
import re
import shutil
import subprocess
import time
from html.parser import HTMLParser
from pathlib import Path

import numpy as np
import pytest

from drake_bpo.cli import main
from drake_bpo.errors import InputError
from drake_bpo.model.generate import example_task_path
from drake_bpo.views.report_page import REPORT_FILE, write_report
from drake_bpo.run.task_run import read_trace

CHROMIUM = Path("/usr/bin/chromium")
BUDGET = "30"  # s CPU of the solve, an upper bound: the run is bounded by MAX_EVALS
#: evaluations of the solve: a count, not seconds, so that the polish stage (its last 10 %) starts at the same
#: evaluation on any machine — with a CPU budget alone one slow evaluation can swallow the stage's share
MAX_EVALS = "150"
ERROR_SAMPLES = 4  # perturbed bases per robustness record
POSITION_ERROR = 0.005  # m
ANGLE_ERROR = 1.0  # deg


# ---- the folders ------------------------------------------------------------------------------------------
@pytest.fixture(scope="module")
def solved(tmp_path_factory) -> Path:
    """A real solve folder: ``drake-bpo solve --report`` on the bundled example task, random search, 150 evaluations."""
    out = tmp_path_factory.mktemp("solve") / "run"
    assert main(["solve", "--optimizer", "random", "--budget", BUDGET, "--max-evals", MAX_EVALS, "--seed", "1", "--out", str(out),
                 "--no-progress", "--report", "--robust-samples", str(ERROR_SAMPLES)]) == 0
    assert (out / REPORT_FILE).is_file()  # solve --report
    return out


def _robustness(solver, result, seed: int) -> dict:
    """A robustness record computed plainly: the base moved by ERROR_SAMPLES seeded random errors (up to
    POSITION_ERROR in each coordinate, up to ANGLE_ERROR about a random axis), each moved base evaluated
    afresh, and the unchanged trajectory checked for collisions at each (the solver scene's margin)."""
    from pydrake.common.eigen_geometry import AngleAxis
    from pydrake.math import RigidTransform, RotationMatrix

    start = time.process_time()
    rng = np.random.default_rng(seed)
    costs, survived = [], 0
    for _ in range(ERROR_SAMPLES):
        axis = rng.normal(size=3)
        angle = math.radians(rng.uniform(-ANGLE_ERROR, ANGLE_ERROR))
        dX = RigidTransform(RotationMatrix(AngleAxis(angle, axis / np.linalg.norm(axis))),
                            rng.uniform(-POSITION_ERROR, POSITION_ERROR, 3))
        X_WB = result.X_WB @ dX
        moved = solver.evaluate(X_WB)
        if moved.success:
            costs.append(moved.cost)
        survived += all(solver.scene.at(X_WB).collision_free(q) for q in result.trajectory.q)
    return {"samples": ERROR_SAMPLES, "position_error_m": POSITION_ERROR, "angle_error_deg": ANGLE_ERROR,
            "seed": seed, "feasible": len(costs), "feasible_share": len(costs) / ERROR_SAMPLES,
            "cost_median_s": float(np.median(costs)) if costs else None,
            "cost_p90_s": float(np.percentile(costs, 90)) if costs else None,
            "cost_worst_s": float(max(costs)) if costs else None,
            "unchanged_margin_m": solver.scene.options.margin, "unchanged_survived": survived,
            "unchanged_share": survived / ERROR_SAMPLES,
            "unchanged_failures": {"collision": ERROR_SAMPLES - survived} if survived < ERROR_SAMPLES else {},
            "cpu_s": time.process_time() - start}


def _entry(rank, result, evaluation, best_cost, solution, report, robustness) -> dict:
    from drake_bpo.model.space import rotation_to_rotvec

    return {"rank": rank, "cost_s": result.cost, "score_s": result.cost, "eval": evaluation,
            "base_params": result.X_WB.translation().tolist(),
            "base_xyz_m": result.X_WB.translation().tolist(),
            "base_rotvec_rad": rotation_to_rotvec(result.X_WB.rotation()).tolist(),
            "gap_s": result.cost - best_cost, "gap_pct": 100.0 * (result.cost - best_cost) / best_cost,
            "solution": solution, "valid": report.valid, "invalid_reasons": report.reasons, "robustness": robustness}


@pytest.fixture(scope="module")
def placed(solved, tmp_path_factory) -> Path:
    """The solve folder with run.json's ``placements`` (and ``top``, ``objective``) as the alternatives
    feature writes them, from real evaluations: rank 1 the solve's best (re-evaluated, with robustness),
    rank 2 the next best base of the trace (with robustness), rank 3 a successful trace base turned
    about z (rotated; no robustness), each with its solution file written and validated."""
    from pydrake.math import RigidTransform, RotationMatrix

    from drake_bpo.model.solution import load_solution, write_solution
    from drake_bpo.pipeline.solver import TaskSolver
    from drake_bpo.model.task import load_task
    from drake_bpo.pipeline.validate import validate

    folder = tmp_path_factory.mktemp("placed") / "run"
    shutil.copytree(solved, folder)
    run = json.loads((folder / "run.json").read_text())
    task = load_task(run["task_file"])
    solver = TaskSolver(task)
    trace = read_trace(folder / "trace.csv")
    params = {r["eval"]: row["params"] for r, row in zip(trace, _csv_rows(folder / "trace.csv"))}
    best = solver.evaluate(load_solution(folder / "solution.json").X_WB)
    assert best.success and best.cost == pytest.approx(run["best_cost_s"], abs=1e-6)
    entries = [_entry(1, best, run["best_eval"], best.cost, "solution.json", validate(task, best.to_solution(solver)),
                      _robustness(solver, best, seed=11))]
    others = sorted((r for r in trace if r["success"] and r["eval"] != run["best_eval"]), key=lambda r: r["cost"])
    X_2 = RigidTransform([float(v) for v in params[others[0]["eval"]].split()])
    second = solver.evaluate(X_2)
    assert second.success
    solution = second.to_solution(solver)
    write_solution(solution, folder / "solution_2.json")
    entries.append(_entry(2, second, others[0]["eval"], best.cost, "solution_2.json", validate(task, solution),
                          _robustness(solver, second, seed=12)))
    for row in others[1:]:  # a turned base: the first that succeeds
        p = [float(v) for v in params[row["eval"]].split()]
        third = solver.evaluate(RigidTransform(RotationMatrix.MakeZRotation(math.radians(15.0)), p))
        if third.success:
            break
    else:
        pytest.fail("no turned base succeeded")
    solution = third.to_solution(solver)
    write_solution(solution, folder / "solution_3.json")
    entries.append(_entry(3, third, None, best.cost, "solution_3.json", validate(task, solution), None))
    run.update({"placements": entries, "objective": "plain",
                "top": {"k": 3, "found": 3, "distance_m": 0.05, "angle_deg": 10.0}})
    (folder / "run.json").write_text(json.dumps(run, indent=2) + "\n")
    return folder


def _csv_rows(path: Path) -> list[dict]:
    import csv

    with open(path, newline="") as fh:
        return list(csv.DictReader(fh))


@pytest.fixture(scope="module")
def page(placed) -> Path:
    return write_report(placed)


# ---- reading the page back --------------------------------------------------------------------------------
class _Page(HTMLParser):
    """The page's tags (name, attributes), its table (rows of {data-key: text}) and its text."""

    def __init__(self):
        super().__init__(convert_charrefs=True)
        self.tags: list[tuple[str, dict]] = []
        self.rows: list[dict[str, str]] = []
        self.text: list[str] = []
        self._row: dict | None = None
        self._cell: str | None = None
        self._in_table = False

    def handle_starttag(self, tag, attrs):
        a = dict(attrs)
        self.tags.append((tag, a))
        if tag == "table" and a.get("id") == "placements-table":
            self._in_table = True
        elif self._in_table and tag == "tr" and "data-rank" in a:
            self._row = {"rank_attr": a["data-rank"]}
            self.rows.append(self._row)
        elif self._row is not None and tag == "td":
            self._cell = a["data-key"]
            self._row[self._cell] = ""

    def handle_endtag(self, tag):
        if tag == "td":
            self._cell = None
        elif tag == "tr":
            self._row = None
        elif tag == "table":
            self._in_table = False

    def handle_data(self, data):
        self.text.append(data)
        if self._cell is not None:
            self._row[self._cell] += data


def _parse(text: str) -> _Page:
    p = _Page()
    p.feed(text)
    p.close()
    return p


def _srcdoc(page: _Page) -> str:
    (frame,) = [a for t, a in page.tags if t == "iframe"]
    return frame["srcdoc"]


def _messages(scene_html: str) -> list[bytes]:
    """The Meshcat commands embedded in the scene (base64 msgpack in data: URIs)."""
    return [base64.b64decode(m) for m in re.findall(r"data:application/octet-binary;base64,([A-Za-z0-9+/=]+)",
                                                    scene_html)]


def _numbers(text: str) -> list[float]:
    return [float(v) for v in re.findall(r"-?\d+(?:\.\d+)?", text)]


def _assert_no_url_loads(tags: list[tuple[str, dict]]):
    for tag, attrs in tags:
        for name in ("src", "href", "srcset", "data", "action"):
            value = attrs.get(name) or ""
            assert not re.match(r"\s*(?:https?:)?//", value, flags=re.I), (tag, name, value[:100])


# ---- the page ---------------------------------------------------------------------------------------------
def test_page_is_one_self_contained_file(page, placed):
    assert page == placed / REPORT_FILE and page.is_file()
    text = page.read_text(encoding="utf-8")
    parsed = _parse(text)
    _assert_no_url_loads(parsed.tags)
    # The page's own tags: no script, no style sheet or image from a file; one iframe, its scene inline.
    assert not [t for t, _ in parsed.tags if t in ("script", "link", "img", "object", "embed")]
    (frame,) = [a for t, a in parsed.tags if t == "iframe"]
    assert "src" not in frame
    # The scene is Meshcat's whole static page, escaped into the attribute, and loads nothing either.
    scene = _srcdoc(parsed)
    assert scene.lstrip().lower().startswith("<!doctype html") or scene.lstrip().lower().startswith("<html")
    assert html.escape(scene, quote=True) in text
    _assert_no_url_loads(_parse(scene).tags)
    assert not re.search(r"""fetch\(\s*["'](?!data:)""", scene)
    messages = _messages(scene)
    assert any(b"set_animation" in m for m in messages)


def test_table_numbers_are_those_of_run_json(page, placed):
    run = json.loads((placed / "run.json").read_text())
    rows = _parse(page.read_text(encoding="utf-8")).rows
    assert [r["rank"] for r in rows] == ["1", "2", "3"]
    for row, p in zip(rows, run["placements"]):
        assert float(row["cost_s"]) == pytest.approx(p["cost_s"], abs=5e-4)
        assert re.fullmatch(r"\d+\.\d{3}", row["cost_s"])  # cycle times with 3 decimals
        assert float(row["gap_s"]) == pytest.approx(p["gap_s"], abs=5e-4)
        assert float(row["gap_pct"]) == pytest.approx(p["gap_pct"], abs=0.05)
        assert _numbers(row["base_xyz_m"]) == pytest.approx(p["base_xyz_m"], abs=5e-4)
        assert _numbers(row["base_rotvec_deg"]) == pytest.approx(np.degrees(p["base_rotvec_rad"]), abs=0.05)
        assert row["valid"] == ("yes" if p["valid"] else "NO")
        assert row["solution"] == p["solution"]
        r = p["robustness"]
        if r is None:
            for key in ("feasible", "cost_median_s", "cost_p90_s", "cost_worst_s", "unchanged"):
                assert row[key] == "–", (key, row[key])
            continue
        k, n, pct = _numbers(row["feasible"])
        assert (k, n) == (r["feasible"], r["samples"]) and pct == pytest.approx(100 * r["feasible_share"], abs=0.5)
        for key in ("cost_median_s", "cost_p90_s", "cost_worst_s"):
            if r[key] is None:
                assert row[key] == "–"
            else:
                assert float(row[key]) == pytest.approx(r[key], abs=5e-4), key
        k, n, pct = _numbers(row["unchanged"])[:3]
        assert (k, n) == (r["unchanged_survived"], r["samples"])
        assert pct == pytest.approx(100 * r["unchanged_share"], abs=0.5)
    # The turned base (rank 3) brings the rotation column; its axis-angle vector is about z.
    assert _numbers(rows[2]["base_rotvec_deg"])[2] == pytest.approx(15.0, abs=0.05)
    assert "score_s" not in rows[0]  # the plain objective: no robust score column


def test_robust_objective_shows_the_score(placed, tmp_path):
    folder = tmp_path / "robust"
    shutil.copytree(placed, folder)
    run = json.loads((folder / "run.json").read_text())
    run["objective"] = "robust"
    (folder / "run.json").write_text(json.dumps(run))
    parsed = _parse(write_report(folder).read_text(encoding="utf-8"))
    assert [float(r["score_s"]) for r in parsed.rows] == pytest.approx([p["score_s"] for p in run["placements"]],
                                                                       abs=5e-4)
    assert "Ranked by the robust score" in " ".join(parsed.text)


def test_header_and_robustness_text(page, placed):
    from drake_bpo import __version__

    run = json.loads((placed / "run.json").read_text())
    text = " ".join(" ".join(_parse(page.read_text(encoding="utf-8")).text).split())
    for fact in (run["task"], "random", "xyz", f"{float(BUDGET):g} s CPU", "plain", __version__):
        assert fact in text, fact
    assert re.search(r"date \d{4}-\d\d-\d\d", text)
    assert "3 found of 3 asked, at least 0.05 m or 10° apart" in text
    # What robustness means, with the bounds of run.json: 5 mm, 1°, the samples.
    margin = run["placements"][0]["robustness"]["unchanged_margin_m"]
    assert (f"rank 1: {ERROR_SAMPLES} bases, each moved by up to 5 mm in position and turned by up to 1° (random "
            f"seed 11); the unchanged trajectory checked with a clearance margin of {1000 * margin:g} mm") in text
    assert "Not evaluated for rank 3" in text


def test_convergence_plot_is_inline_svg(page, placed):
    text = page.read_text(encoding="utf-8")
    m = re.search(r'<section id="convergence">.*?</section>', text, flags=re.S)
    assert m, "no convergence section"
    section = m.group(0)
    assert section.count("<svg") == 1 and "</svg>" in section
    assert "<image" not in section  # vector drawing, no embedded bitmap
    assert not re.search(r"""(?:xlink:)?href\s*=\s*["'](?!#)""", section)
    trace = read_trace(placed / "trace.csv")
    caption = re.search(r"<figcaption>(.*?)</figcaption>", section, flags=re.S).group(1)
    assert f"{len(trace)} evaluations, {sum(r['success'] for r in trace)} of them successful" in caption
    # The marks: the best line, the evaluations (failures above), the first success and the placements.
    assert len(re.findall(r"<path ", section)) > len(trace) // 10
    # solve polishes by default: the stage is shaded and counted
    polished = [r for r in trace if r["phase"] == "polish"]
    assert polished and f"Shaded: the polish stage, {len(polished)} evaluations" in caption
    assert f"{min(r['cost'] for r in trace if r['success']):.3f} s at the end" in caption


def _transforms(messages: list[bytes]) -> dict[str, np.ndarray]:
    """Meshcat path → the 4x4 pose its last set_transform gave it."""
    import msgpack

    out = {}
    for m in messages:
        if b"set_transform" in m:
            d = msgpack.unpackb(m)
            if d.get("type") == "set_transform" and "matrix" in d:
                out[d["path"]] = np.array(d["matrix"], dtype=float).reshape(4, 4).T  # column-major
    return out


def test_ghost_bases_of_the_alternatives_are_in_the_scene(page, placed):
    from drake_bpo.model.space import pose_from_xyz_rotvec

    run = json.loads((placed / "run.json").read_text())
    scene = _srcdoc(_parse(page.read_text(encoding="utf-8")))
    messages = _messages(scene)
    poses = _transforms(messages)
    for p in run["placements"][1:]:
        path = f"/drake_bpo/ghost_bases/rank_{p['rank']}"
        assert any(f"{path}/module/".encode() in m and b"set_object" in m for m in messages), path
        assert any(f"{path}/pin/head".encode() in m for m in messages), path
        # The pedestal stands at the placement's base pose.
        X_WB = pose_from_xyz_rotvec([*p["base_xyz_m"], *p["base_rotvec_rad"]]).GetAsMatrix4()
        assert poses[f"{path}/module/105_body"] == pytest.approx(X_WB, abs=1e-9)
    assert not any(b"/drake_bpo/ghost_bases/rank_1" in m for m in messages)  # the robot stands at rank 1
    (animation,) = [m for m in messages if b"set_animation" in m]
    assert b"/drake_bpo/robot/" in animation and b"ghost_bases" not in animation


def test_ghost_base_stands_at_its_pose():
    """Viewer.show_ghost_base: the pedestal's geometry at X_WB and the pin on top of it, under its label;
    the robot is not drawn by it."""
    from pydrake.math import RigidTransform, RollPitchYaw

    from drake_bpo.model.task import load_task
    from drake_bpo.views.viz import PATHS, Viewer, new_meshcat

    viewer = Viewer(load_task(example_task_path()), meshcat=new_meshcat(0, quiet=True))
    X_WB = RigidTransform(RollPitchYaw(0.0, 0.0, 0.3), [0.2, -0.1, 0.05])
    path = viewer.show_ghost_base(X_WB, "rank_2", (0.6, 0.3, 0.85, 0.45))
    assert path == f"{PATHS['ghost_bases']}/rank_2"
    mc = viewer.meshcat
    assert mc.HasPath(f"{path}/module/105_body/0") and mc.HasPath(f"{path}/pin/head")
    assert not mc.HasPath(PATHS["robot"])
    poses = _transforms(_messages(mc.StaticHtml()))
    assert poses[f"{path}/module/105_body"] == pytest.approx(X_WB.GetAsMatrix4(), abs=1e-12)
    # The pin starts on the module's top face, 0.1 m above B (models/105.urdf), along B's z.
    X_top = X_WB @ RigidTransform([0.0, 0.0, 0.1])
    assert poses[f"{path}/pin"] == pytest.approx(X_top.GetAsMatrix4(), abs=1e-12)


def test_the_solve_reports_its_own_placements(solved):
    """``solve --report``: the page's table is the placements solve wrote into run.json."""
    run = json.loads((solved / "run.json").read_text())
    rows = _parse((solved / REPORT_FILE).read_text(encoding="utf-8")).rows
    assert len(rows) == len(run["placements"]) == run["top"]["found"] >= 1
    for row, p in zip(rows, run["placements"]):
        assert row["rank"] == str(p["rank"]) and row["solution"] == p["solution"]
        assert float(row["cost_s"]) == pytest.approx(p["cost_s"], abs=5e-4)
        assert _numbers(row["feasible"])[:2] == [p["robustness"]["feasible"], ERROR_SAMPLES]


def test_folder_without_placements(solved, tmp_path):
    """A folder of an older solve (run.json without placements): one row from best_cost_s and valid, at
    solution.json's base, no ghosts."""
    from drake_bpo.model.solution import load_solution

    old = tmp_path / "old"
    shutil.copytree(solved, old)
    run = json.loads((old / "run.json").read_text())
    for key in ("placements", "top", "objective", "robust_objective", "best_score_s"):
        run.pop(key, None)
    (old / "run.json").write_text(json.dumps(run, indent=2) + "\n")
    solved = old
    out = write_report(solved, tmp_path / "sub" / "page.html")
    assert out == tmp_path / "sub" / "page.html"
    run = json.loads((solved / "run.json").read_text())
    parsed = _parse(out.read_text(encoding="utf-8"))
    (row,) = parsed.rows
    assert float(row["cost_s"]) == pytest.approx(run["best_cost_s"], abs=5e-4)
    assert (row["gap_s"], row["gap_pct"], row["valid"]) == ("0.000", "0.0", "yes" if run["valid"] else "NO")
    assert _numbers(row["base_xyz_m"]) == pytest.approx(load_solution(solved / "solution.json").X_WB.translation(),
                                                        abs=5e-4)
    assert "base_rotvec_deg" not in row  # an xyz run: no rotation column
    assert not any(b"ghost_bases" in m for m in _messages(_srcdoc(parsed)))
    assert "Not evaluated for this run" in " ".join(parsed.text)


def test_cli_view_folder(placed, tmp_path, capsys):
    assert main(["view", str(placed), "--html", str(tmp_path / "r.html")]) == 0
    assert f"wrote {tmp_path / 'r.html'}" in capsys.readouterr().out
    assert main(["view", str(placed), str(placed / "solution.json")]) == 2
    assert "takes no SOLUTION" in capsys.readouterr().err


def test_bad_folders_are_input_errors_naming_the_file(solved, tmp_path, capsys):
    with pytest.raises(InputError, match="no such folder") as e:
        write_report(tmp_path / "nowhere")
    assert e.value.file == str(tmp_path / "nowhere")
    empty = tmp_path / "empty"
    empty.mkdir()
    with pytest.raises(InputError, match="no run.json") as e:
        write_report(empty)
    assert e.value.file == str(empty / "run.json")

    def folder_with(name: str, change) -> Path:
        f = tmp_path / name
        shutil.copytree(solved, f)
        run = json.loads((f / "run.json").read_text())
        change(run)
        (f / "run.json").write_text(json.dumps(run))
        return f

    failed = folder_with("failed", lambda r: r.update(success=False))
    with pytest.raises(InputError) as e:
        write_report(failed)
    assert (e.value.file, e.value.field) == (str(failed / "run.json"), "success")
    moved = folder_with("moved", lambda r: r.update(task_file=str(tmp_path / "gone.json")))
    with pytest.raises(InputError, match="gone.json") as e:
        write_report(moved)
    assert (e.value.file, e.value.field) == (str(moved / "run.json"), "task_file")
    bad_task = tmp_path / "bad_task.json"
    bad_task.write_text("{not json")
    unreadable = folder_with("unreadable", lambda r: r.update(task_file=str(bad_task)))
    with pytest.raises(InputError, match="malformed JSON") as e:
        write_report(unreadable)
    assert e.value.file == str(bad_task)
    no_file = folder_with("no_file", lambda r: r.update(placements=[{"rank": 1, "cost_s": 9.0, "base_xyz_m": [0, 0, 0],
                                                                      "solution": "solution_9.json"}]))
    with pytest.raises(InputError, match="solution_9.json") as e:
        write_report(no_file)
    assert e.value.field == "placements[0].solution"
    (tmp_path / "broken").mkdir()
    (tmp_path / "broken" / "run.json").write_text("{")
    assert main(["view", str(tmp_path / "broken")]) == 1
    err = capsys.readouterr().err
    assert str(tmp_path / "broken" / "run.json") in err and "Traceback" not in err


# ---- as a person would see it -----------------------------------------------------------------------------
def _chromium(html_file: Path, profile: Path, *extra: str) -> subprocess.CompletedProcess:
    """Headless Chromium on the page (WebGL on the SwiftShader software rasterizer), as in test_viz."""
    cmd = [str(CHROMIUM), "--headless", "--no-sandbox", "--disable-gpu", "--use-angle=swiftshader",
           "--enable-unsafe-swiftshader", "--disable-quic", "--no-first-run", "--disable-background-networking",
           "--disable-component-update", "--disable-sync", "--disable-extensions", "--mute-audio",
           f"--user-data-dir={profile}", "--window-size=1024,900", "--virtual-time-budget=5000", *extra,
           html_file.resolve().as_uri()]
    return subprocess.run(cmd, capture_output=True, text=True, timeout=180)


def _screenshot(html_file: Path, tmp: Path, name: str) -> np.ndarray:
    from PIL import Image

    png = tmp / f"{name}.png"
    run = _chromium(html_file, tmp / f"profile-{name}", f"--screenshot={png}")
    assert png.is_file(), f"no screenshot (exit {run.returncode}): {run.stderr[-2000:]}"
    return np.asarray(Image.open(png).convert("RGB"), dtype=float) / 255.0


needs_chromium = pytest.mark.skipif(not CHROMIUM.is_file() or shutil.which(str(CHROMIUM)) is None,
                                    reason="/usr/bin/chromium is missing (apt-get install chromium)")


@needs_chromium
def test_chromium_renders_the_scene_in_its_frame_and_the_table(page, placed, tmp_path):
    # The table as the browser holds it.
    run = _chromium(page, tmp_path / "profile-dom", "--dump-dom")
    assert run.returncode == 0 and "placements-table" in run.stdout, run.stderr[-2000:]
    rows = _parse(run.stdout).rows
    meta = json.loads((placed / "run.json").read_text())
    assert [float(r["cost_s"]) for r in rows] == pytest.approx([p["cost_s"] for p in meta["placements"]], abs=5e-4)
    # The scene: the page against the same page with an empty frame; where they differ is the scene.
    rgb = _screenshot(page, tmp_path, "page")
    text = page.read_text(encoding="utf-8")
    blank = tmp_path / "blank.html"
    blank.write_text(re.sub(r'srcdoc="[^"]*"', 'srcdoc=""', text, count=1), encoding="utf-8")
    rgb0 = _screenshot(blank, tmp_path, "blank")
    differs = np.abs(rgb - rgb0).max(axis=2) > 0.02
    rows_, cols_ = np.nonzero(differs)
    assert differs.sum() > 100_000, f"the scene changed only {differs.sum()} pixels"
    box = rgb[rows_.min():rows_.max() + 1, cols_.min():cols_.max() + 1]
    assert box.std() > 0.05
    assert len(np.unique((box * 255).astype(np.uint8).reshape(-1, 3), axis=0)) > 1000
    r, g, b = box[..., 0], box[..., 1], box[..., 2]
    orange = (r > 0.5) & (r - b > 0.3) & (r > g + 0.1) & (g > b + 0.05)  # the obstacles (test_viz)
    blue = (b > 0.4) & (b > r + 0.25) & (b > g + 0.1)  # the robot's joint modules (test_viz)
    assert orange.sum() > 1000, f"obstacles: {orange.sum()} pixels"
    assert blue.sum() > 300, f"robot: {blue.sum()} pixels"
    # The frame is below the header and the table below the frame: the page is laid out, not blank.
    assert rgb0.std() > 0.02
