"""The documentation in docs/ builds with warnings as errors, and its results page is what studies/results_page.py
makes of the CSVs in the repository."""

from __future__ import annotations

import json
import subprocess
import sys
import time
from pathlib import Path

import pandas as pd

ROOT = Path(__file__).resolve().parents[1]
SCRIPT = ROOT / "studies" / "results_page.py"


def test_docs_build_with_warnings_as_errors(tmp_path):
    """sphinx-build -W: a broken link between pages, a bad docstring or a module autodoc cannot import fails."""
    out = tmp_path / "html"
    start = time.monotonic()
    proc = subprocess.run([sys.executable, "-m", "sphinx", "-W", "--keep-going", "-q", "-b", "html", str(ROOT / "docs"),
                           str(out), "-d", str(tmp_path / "doctrees")], capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    print(f"docs built in {time.monotonic() - start:.0f} s")
    for page in ("index", "robot", "own_arm", "placements", "report_page", "studies", "how_it_works", "commands",
                 "results", "measured", "python", "api/model", "api/geometry", "api/pipeline", "api/optimizers", "api/run",
                 "api/study", "api/views", "api/cli", "api/core"):
        assert (out / f"{page}.html").is_file(), page
    # the API pages hold the docstrings (autodoc imported the modules), napoleon turned Args: into fields
    pipeline = (out / "api" / "pipeline.html").read_text()
    assert 'id="drake_bpo.pipeline.solver.TaskSolver"' in pipeline and "Parameters" in pipeline
    assert 'id="drake_bpo.pipeline.motion.strategies.STRATEGIES"' in pipeline  # a subpackage's module (recursive)
    assert 'id="drake_bpo.run.placements.robustness"' in (out / "api" / "run.html").read_text()
    assert 'id="drake_bpo.optimizers.polish.Polisher"' in (out / "api" / "optimizers.html").read_text()
    assert (out / "_images" / "polish_gaps.png").is_file()


def test_the_results_page_is_what_the_script_makes_of_the_csvs(tmp_path):
    page = tmp_path / "results.md"
    proc = subprocess.run([sys.executable, str(SCRIPT), "--page", str(page)], capture_output=True, text=True,
                          timeout=300)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    assert "missing" not in proc.stderr, proc.stderr
    assert page.read_text() == (ROOT / "docs" / "results.md").read_text(), \
        "docs/results.md is not what `python studies/results_page.py` makes: run it and commit the page"
    assert (tmp_path / "figures" / "polish_gaps.png").stat().st_size > 10_000


def test_every_figure_of_the_results_page_states_its_code_robot_and_date():
    text = (ROOT / "docs" / "results.md").read_text()
    figures = text.split("\n## ")[1:]
    assert len(figures) == 4
    for figure in figures[:3]:
        assert "Code `" in figure and "robot: the bundled modular robot" in figure and "runs finished 2026-" in figure
    best_known = figures[3]
    rows = [l for l in best_known.splitlines() if l.startswith("| ") and "---" not in l][1:]
    assert len(rows) == len(pd.read_csv(ROOT / "studies" / "best_known.csv"))
    assert all(l.split(" | ")[-2].startswith("`") for l in rows)  # the code column


def test_the_results_page_says_which_csv_is_missing(tmp_path):
    """A clean clone without some CSV still gets a page: the figure is replaced by the reason, also on stderr."""
    empty = tmp_path / "no_data"
    empty.mkdir()
    page = tmp_path / "page" / "results.md"
    proc = subprocess.run([sys.executable, str(SCRIPT), "--data", str(empty), "--page", str(page)],
                          capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    assert f"{empty / 'polish.csv'}: missing" in proc.stderr
    text = page.read_text()
    assert f"*Not generated: `{empty / 'polish.csv'}` is missing" in text
    assert f"*Not generated: `{empty / 'closed_form_ik.csv'}` is missing" in text
    assert f"*Not generated: `{empty / 'fast_evaluation.csv'}` is missing" in text
    assert "## The best known" in text and "| 5g_5o/9 |" in text  # studies/best_known.csv is in the repository


def _index_csv(folder: Path, commit: str, share: float, costs: list[float]) -> None:
    """A bench index.csv of the columns `drake-bpo bench` writes that the snapshot keeps (and versions, config)."""
    folder.mkdir(parents=True)
    rows = [{"run_id": f"t{i}__random__xyz_rotvec__s1", "task_id": f"set/t{i}", "task_set": "hard",
             "optimizer": "random", "space": "xyz_rotvec", "seed": 1, "budget_s": 60.0, "goal_order": "task",
             "status": "ok", "success": True, "valid": True, "best_cost": c, "n_evals": 100, "cpu_s": 60.0,
             "finished": "2026-12-20T10:00:00+00:00", "robot": "",
             "versions": json.dumps({"drake_bpo_commit": commit}), "config": json.dumps({"polish": {"share": share}})}
            for i, c in enumerate(costs)]
    pd.DataFrame(rows).to_csv(folder / "index.csv", index=False)


def test_collect_snapshots_bench_folders_and_leaves_a_missing_one_alone(tmp_path):
    out, data = tmp_path / "out", tmp_path / "data"
    _index_csv(out / "polish27" / "plain", "0123456789abcdef", 0.0, [10.0, 12.0])
    _index_csv(out / "polish27" / "polish", "0123456789abcdef+dirty", 0.1, [9.5, 12.0])
    proc = subprocess.run([sys.executable, str(SCRIPT), "--collect", str(out), "--data", str(data),
                           "--page", str(tmp_path / "page" / "results.md")], capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    snap = pd.read_csv(data / "polish.csv", keep_default_na=False)
    assert list(snap["label"]) == ["plain", "plain", "polished", "polished"]
    assert list(snap["code"]) == ["0123456", "0123456", "0123456+dirty", "0123456+dirty"]
    assert list(snap["polish"]) == [0.0, 0.0, 0.1, 0.1]
    assert "config" not in snap and "versions" not in snap
    assert "quality26/before_0/index.csv: missing" in proc.stderr and not (data / "closed_form_ik.csv").exists()
    text = (tmp_path / "page" / "results.md").read_text()
    assert "Code `0123456`, `0123456+dirty`; robot: the bundled modular robot" in text
    assert "runs finished 2026-12-20" in text
