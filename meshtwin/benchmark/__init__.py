"""The benchmark: the paper's protocol on the synthetic scenarios, every method, the scores and
the report (``compare/README.md`` describes the protocol).

Stages and the objects between them::

    BenchmarkConfig --prepare_data--> BenchmarkData --simulate_twins--> TwinPredictions
        --run_method (per registered Method)--> MethodRankings --score_methods--> Results
        --write_report--> tables, figures, report.md

* :mod:`~meshtwin.benchmark.protocol`: configuration, data, splits, calibration, paper numbers;
* :mod:`~meshtwin.benchmark.twins`: one twin per test/calibration sample, both simulators;
* :mod:`~meshtwin.benchmark.methods`: the method registry (one :func:`register` per method);
  :mod:`~meshtwin.benchmark.site_rows` registers the rows on the calibrated sites
  (:mod:`~meshtwin.benchmark.site_calibration`);
* :mod:`~meshtwin.benchmark.scoring`: DBA, L1 accuracy, L2 power loss;
* :mod:`~meshtwin.benchmark.results`: ``results.json`` (:class:`Results`, validation);
* :mod:`~meshtwin.benchmark.report`: tables (Markdown, CSV), figures, ``report.md``;
* :mod:`~meshtwin.benchmark.runner`: :func:`run_benchmark`, all of it in order.
"""

from meshtwin.benchmark import (
    fidelity_errors,  # noqa: F401 (registers the error-source rows)
    position_rows,  # noqa: F401 (registers the position-trained rows)
    site_rows,  # noqa: F401 (registers the calibrated-site rows)
)
from meshtwin.benchmark.methods import (
    Method,
    MethodContext,
    MethodRankings,
    Prediction,
    Rankings,
    get_method,
    method_names,
    register,
)
from meshtwin.benchmark.protocol import (
    PAPER_NUMBERS,
    BenchmarkConfig,
    BenchmarkData,
    demo_config,
    prepare_data,
    scenario_files,
)
from meshtwin.benchmark.results import Results, validate_results
from meshtwin.benchmark.runner import run_benchmark

__all__ = [
    "PAPER_NUMBERS",
    "BenchmarkConfig",
    "BenchmarkData",
    "Method",
    "MethodContext",
    "MethodRankings",
    "Prediction",
    "Rankings",
    "Results",
    "demo_config",
    "get_method",
    "method_names",
    "prepare_data",
    "register",
    "run_benchmark",
    "scenario_files",
    "validate_results",
]
