"""Meshcat views: what the viewer puts into Meshcat, the static HTML page (self-contained, animated),
and that page as a person would see it, rendered by headless Chromium."""

from __future__ import annotations

import base64
import re
import shutil
import subprocess
from pathlib import Path

import numpy as np
import pytest

from drake_bpo.cli import main
from drake_bpo.errors import DrakeBpoError, InputError, SolutionError
from drake_bpo.model.generate import example_task_path
from drake_bpo.model.solution import write_solution
from drake_bpo.model.task import load_task
from drake_bpo.views.viz import PATHS, Viewer, new_meshcat, write_html
from tests.conftest import first_success

CHROMIUM = Path("/usr/bin/chromium")


@pytest.fixture(scope="module")
def solved():
    """The bundled example task and a real solution of it: the first success among seeded random
    base positions."""
    task = load_task(example_task_path())
    solver, result = first_success(task)
    return task, result.to_solution(solver)


@pytest.fixture(scope="module")
def page(solved, tmp_path_factory) -> Path:
    """The static HTML page of the solution, written by write_html."""
    task, solution = solved
    path = write_html(task, solution, tmp_path_factory.mktemp("html") / "sub" / "view.html")
    return path


def _messages(html: str) -> list[bytes]:
    """The Meshcat commands embedded in a static page (base64 msgpack in data: URIs)."""
    return [base64.b64decode(m) for m in re.findall(r'data:application/octet-binary;base64,([A-Za-z0-9+/=]+)', html)]


# ---- the viewer's Meshcat paths ---------------------------------------------------------------------------
def test_viewer_draws_the_task_then_the_robot(solved):
    task, solution = solved
    viewer = Viewer(task, meshcat=new_meshcat(0))
    mc = viewer.meshcat
    assert viewer.url.startswith("http://localhost:")
    for name in ("obstacles", "base_placement", "goals"):
        assert mc.HasPath(PATHS[name]), name
    for goal in task.goals:
        assert mc.HasPath(f"{PATHS['goals']}/{goal.id}")
    assert not mc.HasPath(PATHS["robot"]) and not mc.HasPath(PATHS["tcp_path"])

    viewer.show_base([0.3, -0.2, 0.1, 0.0, 0.0, 0.5])
    assert mc.HasPath(PATHS["robot"])
    assert mc.HasPath(f"{PATHS['robot']}/robot_0_105")  # the base module, by its model instance
    assert not mc.HasPath(PATHS["tcp_path"])

    viewer.show_solution(solution)
    assert mc.HasPath(PATHS["tcp_path"])
    p_WT = viewer.tcp_positions(solution)
    assert p_WT.shape == (3, len(solution.t))
    # The TCP path passes through every goal (within the goals' 1 mm tolerance).
    for goal in task.goals:
        assert np.linalg.norm(p_WT - goal.X_WG.translation()[:, None], axis=0).min() < 2e-3

    viewer.show_base(solution.X_WB, solution.q[0])  # back to a still pose: no path, no animation
    assert not mc.HasPath(PATHS["tcp_path"]) and mc.HasPath(PATHS["robot"])


def test_viewer_rejects_bad_input(solved):
    task, solution = solved
    viewer = Viewer(task, meshcat=new_meshcat(0))
    with pytest.raises(InputError, match="3 numbers"):
        viewer.show_base([1.0, 2.0])
    with pytest.raises(InputError, match="6 finite joint angles"):
        viewer.show_base([0.0, 0.0, 0.0], q=[0.1])
    other = load_task(example_task_path("hard_0"))
    with pytest.raises(SolutionError, match="header.ID"):
        Viewer(other, meshcat=viewer.meshcat).show_solution(solution)


# ---- the static page --------------------------------------------------------------------------------------
def test_static_html_is_self_contained_and_animated(page, solved):
    task, solution = solved
    assert page.is_file()
    html = page.read_text(encoding="utf-8")
    # Nothing is loaded from elsewhere: no script, style sheet, image or frame from a URL, and every
    # embedded Meshcat command is a data: URI.
    for tag in re.findall(r"<(?:script|link|img|iframe)\b[^>]*>", html, flags=re.I):
        assert not re.search(r"""(?:src|href)\s*=\s*["']?(?:https?:)?//""", tag, flags=re.I), tag
    assert not re.search(r"""fetch\(\s*["'](?!data:)""", html)
    messages = _messages(html)
    assert any(b"/drake_bpo/obstacles/" in m and b"set_object" in m for m in messages)
    (animation,) = [m for m in messages if b"set_animation" in m]
    bodies = set(re.findall(rb"/drake_bpo/robot/[\w.-]+/[\w.-]+", animation))
    assert len(bodies) >= 5, bodies  # every module's bodies move
    frames = animation.count(b"\xa4time")  # msgpack key "time": one per keyframe and track
    assert frames >= solution.duration * 30 * len(bodies), (frames, solution.duration)


def test_cli_writes_the_page(solved, tmp_path, capsys):
    task, solution = solved
    sol = tmp_path / "solution.json"
    write_solution(solution, sol)
    out = tmp_path / "cli.html"
    assert main(["view", str(task.path), str(sol), "--html", str(out)]) == 0
    assert f"wrote {out}" in capsys.readouterr().out
    assert any(b"set_animation" in m for m in _messages(out.read_text(encoding="utf-8")))
    assert main(["view", str(task.path), "--base", "0.2", "0.1", "0", "--no-wait"]) == 0
    assert "http://localhost:" in capsys.readouterr().out
    assert main(["view", str(task.path), "--base", "1", "2", "--no-wait"]) == 2  # a bad argument
    assert "--base" in capsys.readouterr().err
    assert main(["view", str(example_task_path("hard_0")), str(sol), "--no-wait"]) == 1
    assert "header.ID" in capsys.readouterr().err


def test_cli_serves_until_ctrl_c(solved, tmp_path):
    """``drake-bpo view TASK SOLUTION`` serves the page over http until SIGINT, then exits 0."""
    import signal
    import sys
    import urllib.request

    task, solution = solved
    sol = tmp_path / "solution.json"
    write_solution(solution, sol)
    proc = subprocess.Popen([sys.executable, "-m", "drake_bpo.cli", "view", str(task.path), str(sol)],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        lines = []
        for line in proc.stdout:
            lines.append(line)
            if line.startswith("serving"):
                break
        (url,) = [ln.split()[-1] for ln in lines if ln.startswith("Meshcat: ")]
        with urllib.request.urlopen(url, timeout=30) as response:
            assert response.status == 200 and b"meshcat" in response.read().lower()
        proc.send_signal(signal.SIGINT)
        out, err = proc.communicate(timeout=30)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.communicate()
    assert proc.returncode == 0, "".join(lines) + out + err
    assert "Traceback" not in err


def test_meshcat_on_a_taken_port_is_a_clean_error():
    import socket

    with socket.socket() as s:
        s.bind(("localhost", 0))
        s.listen()
        with pytest.raises(DrakeBpoError, match="cannot start Meshcat on port"):
            new_meshcat(s.getsockname()[1])


# ---- as a person would see it -----------------------------------------------------------------------------
def _screenshot(html: Path, png: Path, profile: Path, budget_ms: int = 4000) -> subprocess.CompletedProcess:
    """Headless Chromium renders the page (WebGL on the SwiftShader software rasterizer) to a PNG."""
    cmd = [str(CHROMIUM), "--headless", "--no-sandbox", "--disable-gpu", "--use-angle=swiftshader",
           "--enable-unsafe-swiftshader", "--disable-quic", "--no-first-run", "--disable-background-networking",
           "--disable-component-update", "--disable-sync", "--disable-extensions", "--mute-audio",
           f"--user-data-dir={profile}", f"--screenshot={png}", "--window-size=1024,768",
           f"--virtual-time-budget={budget_ms}", html.resolve().as_uri()]
    return subprocess.run(cmd, capture_output=True, text=True, timeout=120)


@pytest.mark.skipif(not CHROMIUM.is_file() or shutil.which(str(CHROMIUM)) is None,
                    reason="/usr/bin/chromium is missing (apt-get install chromium)")
def test_static_html_renders_robot_and_obstacles_in_chromium(page, tmp_path):
    from PIL import Image

    png = tmp_path / "view.png"
    run = _screenshot(page, png, tmp_path / "profile")
    assert png.is_file(), f"no screenshot (exit {run.returncode}): {run.stderr[-2000:]}"
    rgb = np.asarray(Image.open(png).convert("RGB"), dtype=float) / 255.0
    assert rgb.shape == (768, 1024, 3)
    # Not blank: a failed WebGL context leaves one flat colour.
    assert rgb.std() > 0.08
    assert len(np.unique((rgb * 255).astype(np.uint8).reshape(-1, 3), axis=0)) > 1000
    r, g, b = rgb[..., 0], rgb[..., 1], rgb[..., 2]
    # The obstacles: scene.OBSTACLE_COLOR (0.8, 0.45, 0.2), translucent, shaded.
    orange = (r > 0.5) & (r - b > 0.3) & (r > g + 0.1) & (g > b + 0.05)
    # The robot's joint modules: models/1.urdf and 2.urdf (0.15, 0.35, 0.75), shaded.
    blue = (b > 0.4) & (b > r + 0.25) & (b > g + 0.1)
    # The TCP path: viz.TCP_PATH_COLOR (0.85, 0.1, 0.55), a thin line.
    magenta = (r > 0.6) & (b > 0.3) & (g < 0.35) & (r > b)
    assert orange.sum() > 1000, f"obstacles: {orange.sum()} pixels"
    assert blue.sum() > 300, f"robot: {blue.sum()} pixels"
    assert magenta.sum() > 100, f"TCP path: {magenta.sum()} pixels"
