"""The committed profile runs (optimize/results/profiles): ``clutchjax optimize`` from the
repository.

    python -m optimize.profiles [--family bernstein|monotone] [--knots K] [--steps N] [--out DIR] [--json]

is ``clutchjax optimize`` with the same options, defaults and outputs (the engine is
:mod:`clutchjax.studies.profile_optimization`; ``clutchjax optimize --help`` lists the options). The
committed run was made with

    python -m optimize.profiles --knots 48 --steps 300 --out optimize/results/profiles
"""

from __future__ import annotations

import sys

from clutchjax import cli

__all__ = ["main"]


def main(argv=None) -> int:
    """``clutchjax optimize`` with ``argv`` (default: the command line); float64 is switched
    on once, in :func:`clutchjax.cli.main`."""
    return cli.main(["optimize", *(sys.argv[1:] if argv is None else argv)])


if __name__ == "__main__":
    sys.exit(main())
