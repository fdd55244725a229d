"""The paper calibration study (optimize/results/calibration): ``clutchjax calibrate`` with
the committed results' folder as its default output.

    python -m optimize.calibrate [--out DIR] [--steps N] [--lr LR] [--restart] [--params FILE] [--dt SECONDS]

fits the 13 parameters the paper does not state (:data:`clutchjax.studies.paper.PAPER_FREE`,
bounded to the friction material's published ranges) to every number the paper reports
(:data:`clutchjax.studies.paper.TARGETS`; weight 0: shown, not fitted), by gradient descent through
the coupled model over the sigmoid case and the four strategies at 6000 r/min. The engine is
:mod:`clutchjax.studies.calibration`; ``clutchjax calibrate --help`` lists the options.

The committed calibration ran in two stages:

1. from our engineering estimates (``optimize/estimates.toml``) on a 101 × 16 thermal grid:
   ``stage1_calibrated.toml``, ``stage1_report.md``; its result is the package's
   ``clutchjax/data/calibration_start.toml``;
2. from there on the 101 × 61 fit grid (:data:`clutchjax.studies.calibration.FIT_CONFIG`), which is
   what ``python -m optimize.calibrate`` runs: ``calibrated.toml``, ``report.json``,
   ``report.md``. The package's default parameters (``clutchjax/data/paper_case.toml``) are
   this result, rounded.

Outputs in DIR (default ``optimize/results/calibration``), each written atomically:
``checkpoint.npz`` every 10 steps (a rerun resumes from it), ``calibrated.toml``,
``report.json`` and ``report.md``.
"""

from __future__ import annotations

import sys
from pathlib import Path

from clutchjax import cli

__all__ = ["RESULTS", "main"]

RESULTS = Path(__file__).resolve().parent / "results" / "calibration"


def main(argv=None) -> int:
    """``clutchjax calibrate`` with ``argv`` (default: the command line), writing into
    :data:`RESULTS` unless ``--out`` says otherwise; float64 is switched on once, in
    :func:`clutchjax.cli.main`."""
    return cli.main(["calibrate", *(sys.argv[1:] if argv is None else argv)], defaults={"calibrate": {"out": RESULTS}})


if __name__ == "__main__":
    sys.exit(main())
