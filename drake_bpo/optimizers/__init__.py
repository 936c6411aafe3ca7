"""Base-pose optimizers behind one ask/tell interface (see ``base.py`` for the contract).

One optimizer per file, registered by name: ``dummy``, ``random``, ``ga``, ``bo``, ``sgd``, ``tpe``,
``cmaes`` (in ``cma_es.py``, which cannot shadow the ``cmaes`` package); the polish stage every run can
end with in ``polish.py`` (its settings, light to import, in ``polish_settings.py``).

The names below load ``base.py`` on first use, so importing a light module of this package
(``polish_settings``) does not load the optimizers.
"""

from __future__ import annotations

import importlib
from typing import Any

__all__ = ["Budget", "Optimizer", "RunResult", "make_optimizer", "optimizer_names", "run"]


def __getattr__(name: str) -> Any:
    if name in __all__:
        return getattr(importlib.import_module("drake_bpo.optimizers.base"), name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
