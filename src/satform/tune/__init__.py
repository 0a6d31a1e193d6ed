"""``satform tune``: scenario gains chosen by a constrained search over campaigns (optuna).

* :mod:`~satform.tune.space` — ``--param KEY=LOW:HIGH[:log|:int]`` / ``KEY=[A, B]``;
* :mod:`~satform.tune.expressions` — objectives and constraints over metrics and keys;
* :mod:`~satform.tune.runner` — the search, resumable (:func:`run_tune`);
* :mod:`~satform.tune.outputs`, :mod:`~satform.tune.report` — table, best scenario, report.
"""

from .runner import TuneError, TuneResult, run_tune

__all__ = ["TuneError", "TuneResult", "run_tune"]
