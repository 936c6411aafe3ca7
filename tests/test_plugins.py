"""Optimizer plugins: packages that declare an entry point in group ``drake_bpo.optimizers``.

The example package ``tests/plugin_pkg`` is installed with pip (``--target`` a temporary folder that the
commands get on their path, no venv: pip builds it from its pyproject.toml like any package) and
benchmarked against ``random`` by ``drake-bpo bench``, in the bench's worker processes, with no setting.
The registry's cases (a module or a class entry point, a plugin that fails to import, one that takes a
bundled name, the deprecated ``DRAKE_BPO_PLUGINS``) use distributions written here: a ``*.dist-info``
folder with ``METADATA`` and ``entry_points.txt`` on ``sys.path``, which ``importlib.metadata`` finds as it
finds an installed package's.
"""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
import warnings
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from pydrake.math import RigidTransform

from drake_bpo.errors import DrakeBpoError
from drake_bpo.model.generate import example_task_path
from drake_bpo.optimizers import base
from drake_bpo.optimizers.base import ENTRY_POINT_GROUP, Evaluation, PluginError, make_optimizer, optimizer_names
from drake_bpo.model.space import Space
from drake_bpo.study.grid import PLUGINS_ENV, load_plugins
from tests.conftest import ROOT

PY = sys.executable
PLUGIN_PKG = ROOT / "tests" / "plugin_pkg"


def write_plugin_dist(folder: Path, dist: str, entry_points: dict[str, str], modules: dict[str, str]) -> Path:
    """An installed distribution ``dist`` in ``folder`` (to be put on the path): the ``modules``' sources
    and ``dist-0.dist-info`` with the ``entry_points`` (name -> ``module`` or ``module:Class``) in group
    :data:`ENTRY_POINT_GROUP`. Returns ``folder``."""
    folder.mkdir(parents=True, exist_ok=True)
    for module, source in modules.items():
        (folder / f"{module}.py").write_text(source)
    info = folder / f"{dist}-0.dist-info"
    info.mkdir()
    (info / "METADATA").write_text(f"Metadata-Version: 2.1\nName: {dist}\nVersion: 0\n")
    lines = [f"[{ENTRY_POINT_GROUP}]"] + [f"{name} = {value}" for name, value in entry_points.items()]
    (info / "entry_points.txt").write_text("\n".join(lines) + "\n")
    return folder


@pytest.fixture()
def fresh_registry(monkeypatch):
    """The registry as a new process has it: the bundled optimizers (and those registered so far) and no
    plugin loaded yet; restored afterwards, and the plugin modules (``ep_*``) imported are forgotten."""
    optimizer_names()
    monkeypatch.setattr(base, "_REGISTRY", dict(base._REGISTRY))
    monkeypatch.setattr(base, "_plugins_loaded", False)
    yield
    for module in [m for m in sys.modules if m.startswith(("ep_", "env_plugin_"))]:
        del sys.modules[module]


def install(tmp_path: Path, monkeypatch, dist: str, entry_points: dict[str, str], modules: dict[str, str]) -> None:
    monkeypatch.syspath_prepend(str(write_plugin_dist(tmp_path / dist, dist, entry_points, modules)))


CENTRE = '''
import numpy as np
from drake_bpo.optimizers.base import Optimizer

class Centre(Optimizer):
    """The centre of the bounds, always."""
    name = "{name}"

    def ask(self):
        return (np.asarray(self.space.lower) + np.asarray(self.space.upper)) / 2
'''


def box() -> Space:
    return Space("xyz", -np.ones(3), np.ones(3), RigidTransform())


# ---- the registry finds entry points -------------------------------------------------------------------
def test_class_and_module_entry_points_are_found_at_lookup(tmp_path, monkeypatch, fresh_registry):
    registered = "from drake_bpo.optimizers.base import register\n" + CENTRE.format(name="centre_b").replace(
        "class Centre", "@register\nclass Centre")
    install(tmp_path, monkeypatch, "ep-plugins", {"centre_a": "ep_class_mod:Centre", "centre_b": "ep_registered_mod",
                                                  "centre_c": "ep_plain_mod"},
            {"ep_class_mod": CENTRE.format(name="centre_a"), "ep_registered_mod": registered,
             "ep_plain_mod": CENTRE.format(name="centre_c")})
    names = optimizer_names()
    assert {"centre_a", "centre_b", "centre_c"} <= set(names) and {"random", "ga", "sgd"} <= set(names)
    for name in ("centre_a", "centre_b", "centre_c"):
        opt = make_optimizer(name, box(), 0)
        assert opt.name == name and np.array_equal(opt.ask(), np.zeros(3))
        opt.tell(np.zeros(3), Evaluation(1.0, True))
    assert optimizer_names() == names  # loaded once: the second lookup finds the same
    # drake-bpo solve finds it by name
    from drake_bpo.cli import main

    out = tmp_path / "solve"
    status = main(["solve", "--optimizer", "centre_c", "--max-evals", "2", "--budget", "20", "--polish", "0",
                   "--no-progress", "--no-precheck", "--out", str(out)])
    assert status in (0, 1), status  # 1: no feasible base among the two
    trace = pd.read_csv(out / "trace.csv")
    assert len(trace) == 2 and trace["params"].nunique() == 1  # the centre, twice


def test_a_plugin_that_fails_to_import_is_named(tmp_path, monkeypatch, fresh_registry, capsys):
    install(tmp_path, monkeypatch, "broken-plugin", {"broken": "ep_broken_mod:Broken"},
            {"ep_broken_mod": "import no_such_module_anywhere\n"})
    with pytest.raises(PluginError) as err:
        optimizer_names()
    message = str(err.value)
    assert message.startswith("optimizer plugin 'broken' (entry point broken = ep_broken_mod:Broken in group "
                              "drake_bpo.optimizers, from broken-plugin 0) failed to load")
    assert "ModuleNotFoundError: No module named 'no_such_module_anywhere'" in message
    assert isinstance(err.value, DrakeBpoError)
    # the commands say it in one line, without a traceback
    from drake_bpo.cli import main

    assert main(["solve", "--optimizer", "random", "--budget", "1"]) == 1
    stderr = capsys.readouterr().err
    assert stderr.startswith("drake-bpo solve: error: optimizer plugin 'broken'") and "Traceback" not in stderr


@pytest.mark.parametrize("entry_point,source,why", [
    ("ga = ep_clash_mod:Centre", CENTRE.format(name="ga"), "'ga' is the name of a bundled optimizer"),
    ("mine = ep_clash_mod", "from drake_bpo.optimizers.base import register\n"
     + CENTRE.format(name="random").replace("class Centre", "@register\nclass Centre"),
     "an optimizer named 'random' is already registered (a bundled optimizer: RandomSearch)"),
    ("other = ep_clash_mod:Centre", CENTRE.format(name="centre"), "the class's name is 'centre'; it must be"),
    ("centre = ep_clash_mod", "X = 1\n", "module ep_clash_mod registers no optimizer named 'centre'"),
    ("centre = ep_clash_mod:X", "X = 1\n", "ep_clash_mod:X is not a module or an Optimizer subclass"),
])
def test_a_plugin_that_takes_a_bundled_name_or_names_no_optimizer_is_refused(tmp_path, monkeypatch, fresh_registry,
                                                                              entry_point, source, why):
    name, value = (s.strip() for s in entry_point.split("="))
    install(tmp_path, monkeypatch, "clash-plugin", {name: value}, {"ep_clash_mod": source})
    with pytest.raises(PluginError, match=f"optimizer plugin '{name}'") as err:
        optimizer_names()
    assert why in str(err.value)
    assert base._REGISTRY["ga"].__module__ == "drake_bpo.optimizers.ga"
    assert base._REGISTRY["random"].__module__ == "drake_bpo.optimizers.random_search"


def test_a_plugin_whose_constructor_is_not_its_schema_is_refused(tmp_path, monkeypatch, fresh_registry):
    source = '''
from drake_bpo.optimizers.base import Optimizer
from drake_bpo.optimizers.schema import Param

class Drifted(Optimizer):
    name = "drifted"
    schema = (Param("step", "float", 0.1, "a step", low=0),)

    def __init__(self, space, seed=0, kinematics=None, *, step: float = 0.2, **unknown):
        super().__init__(space, seed, kinematics, step=step, **unknown)
'''
    install(tmp_path, monkeypatch, "drifted-plugin", {"drifted": "ep_drifted_mod:Drifted"}, {"ep_drifted_mod": source})
    with pytest.raises(PluginError, match=r"keyword-only parameters \{'step': 0.2\} differ from the schema's "
                                          r"hyperparameters \{'step': 0.1\}"):
        optimizer_names()


def test_the_plugins_environment_variable_still_works_with_a_deprecation_warning(tmp_path, monkeypatch,
                                                                                 fresh_registry):
    source = "from drake_bpo.optimizers.base import register\n" + CENTRE.format(name="env_centre").replace(
        "class Centre", "@register\nclass Centre")
    (tmp_path / "env_plugin_mod.py").write_text(source)
    monkeypatch.syspath_prepend(str(tmp_path))
    monkeypatch.setenv(PLUGINS_ENV, "env_plugin_mod")
    with pytest.warns(FutureWarning, match="DRAKE_BPO_PLUGINS .* entry point in group 'drake_bpo.optimizers'"):
        assert load_plugins() == ["env_plugin_mod"]
    assert "env_centre" in optimizer_names()
    monkeypatch.delenv(PLUGINS_ENV)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        assert load_plugins() == []  # nothing named: no warning


# ---- the example package, installed with pip, benchmarked by drake-bpo bench ---------------------------------
@pytest.fixture(scope="module")
def plugin_site(tmp_path_factory) -> Path:
    """tests/plugin_pkg installed by pip into a fresh folder (built from a copy, so that the build leaves
    nothing in the source tree); the folder goes on the commands' PYTHONPATH."""
    tmp = tmp_path_factory.mktemp("plugin_site")
    source, site = tmp / "src", tmp / "site"
    shutil.copytree(PLUGIN_PKG, source, ignore=shutil.ignore_patterns("build", "*.egg-info", "__pycache__"))
    done = subprocess.run([PY, "-m", "pip", "install", "--no-deps", "--quiet", "--target", str(site), str(source)],
                          capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stdout + done.stderr
    assert (site / "bpo_example_plugin-0.1.0.dist-info" / "entry_points.txt").is_file()
    return site


def plugin_env(site: Path) -> dict[str, str]:
    env = {k: v for k, v in os.environ.items() if k != PLUGINS_ENV}
    env["PYTHONPATH"] = os.pathsep.join(filter(None, [str(site), os.environ.get("PYTHONPATH")]))
    return env


def test_bench_runs_an_installed_plugin_against_random(tmp_path, plugin_site):
    out = tmp_path / "out"
    done = subprocess.run([PY, "-m", "drake_bpo.cli", "bench", "--tasks", str(example_task_path("simple_0")),
                           "--optimizers", "local_random", "random", "--spaces", "xyz", "--seeds", "1",
                           "--budget", "1", "--workers", "2", "--out", str(out), "--no-progress"],
                          capture_output=True, text=True, env=plugin_env(plugin_site), timeout=600)
    assert done.returncode == 0, done.stdout + done.stderr
    index = pd.read_csv(out / "index.csv").set_index("optimizer")
    assert sorted(index.index) == ["local_random", "random"]
    assert (index["status"] == "ok").all() and (index["n_evals"] > 0).all(), index.to_string()
    assert "FutureWarning" not in done.stderr and "DeprecationWarning" not in done.stderr
    trace = pd.read_csv(out / "runs" / index.loc["local_random", "run_id"] / "trace.csv")
    assert len(trace) == index.loc["local_random", "n_evals"]
