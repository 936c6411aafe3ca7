"""drake_bpo: robot base-pose optimization on Drake.

The package is laid out by layer, in the order data flows:

- ``drake_bpo.model``: the task and robot model (CoBRA tasks and solutions, the base parameter spaces, the robot
  assembly, generated tasks)
- ``drake_bpo.geometry``: the scene and its geometry (the placed scene, meshes, exact distances)
- ``drake_bpo.pipeline``: the solver's stages (reach, IK, motion, timing) and the solver that chains them
- ``drake_bpo.optimizers``: the base-pose optimizers behind one ask/tell interface
- ``drake_bpo.run``: one run (its configuration, the run path of solve, bench and tune, alternatives and robustness)
- ``drake_bpo.study``: studies (grids of runs, executors, records, statistics, tuning, the best-known table)
- ``drake_bpo.views``, ``drake_bpo.cli``: the faces (meshcat views, the report page, the command line)

Nothing heavy is imported here: ``import drake_bpo`` stays cheap, the Drake-backed modules load on use.

The modules' old flat paths (``drake_bpo.scene``, ``drake_bpo.solver``, ...) keep working for one release:
importing one gives the module at its new path (the same module object) and a ``DeprecationWarning``.
"""

from __future__ import annotations

import importlib
import importlib.abc
import importlib.util
import sys
import warnings

__version__ = "0.1.0"

#: old flat module name -> its path under the layer subpackages (kept for one release)
MOVED: dict[str, str] = {
    "analytic_ik": "pipeline.analytic_ik",
    "best_known": "study.best_known",
    "config": "run.config",
    "generate": "model.generate",
    "goals": "model.goals",
    "ik": "pipeline.ik",
    "jsonio": "model.jsonio",
    "kinematics": "pipeline.kinematics",
    "mesh_distance": "geometry.mesh_distance",
    "meshes": "geometry.meshes",
    "motion": "pipeline.motion",
    "placements": "run.placements",
    "reachability": "pipeline.reachability",
    "report_page": "views.report_page",
    "robot": "model.robot",
    "run_config": "run.run_config",
    "scene": "geometry.scene",
    "solution": "model.solution",
    "solver": "pipeline.solver",
    "space": "model.space",
    "task": "model.task",
    "task_run": "run.task_run",
    "timing": "pipeline.timing",
    "tolerance": "model.tolerance",
    "urdf_robot": "model.urdf_robot",
    "validate": "pipeline.validate",
    "viz": "views.viz",
}


class _MovedLoader(importlib.abc.Loader):
    def __init__(self, new: str):
        self.new = new

    def create_module(self, spec):
        warnings.warn(f"{spec.name} moved to {self.new}; the old path goes in the next release",
                      DeprecationWarning, stacklevel=3)
        module = importlib.import_module(self.new)
        self._spec = module.__spec__
        return module

    def exec_module(self, module) -> None:
        module.__spec__ = self._spec  # the import system set the old path's spec on it: give it back its own


class _MovedFinder(importlib.abc.MetaPathFinder):
    """Resolves ``drake_bpo.<old>[.sub]`` to the module at its new path (see :data:`MOVED`)."""

    def find_spec(self, fullname, path=None, target=None):
        head, _, tail = fullname.partition(".")
        if head != __name__ or not tail:
            return None
        first, _, rest = tail.partition(".")
        if first not in MOVED:
            return None
        new = f"{__name__}.{MOVED[first]}" + (f".{rest}" if rest else "")
        return importlib.util.spec_from_loader(fullname, _MovedLoader(new))


if not any(isinstance(f, _MovedFinder) for f in sys.meta_path):
    sys.meta_path.insert(0, _MovedFinder())  # before the path finders: an old path must not find a stale copy
