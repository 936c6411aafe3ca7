"""Base-pose optimizers behind one ask/tell interface (see ``base.py`` for the contract).

One optimizer per file, registered by name: ``dummy``, ``random``, ``ga``, ``bo``, ``sgd``, ``tpe``,
``cmaes`` (in ``cma_es.py``, which cannot shadow the ``cmaes`` package).
"""

from drake_bpo.optimizers.base import Budget, Optimizer, RunResult, make_optimizer, optimizer_names, run

__all__ = ["Budget", "Optimizer", "RunResult", "make_optimizer", "optimizer_names", "run"]
