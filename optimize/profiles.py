"""The committed profile runs (optimize/results/profiles): ``clutchjax optimize`` from the
repository.

    python -m optimize.profiles [--family bernstein|monotone] [--knots K] [--steps N] [--out DIR] [--json]

is ``clutchjax optimize`` with the same options, defaults and outputs (the engine is
:mod:`clutchjax.profile_optimization`; ``clutchjax optimize --help`` lists the options). The
committed run was made with

    python -m optimize.profiles --knots 48 --steps 300 --out optimize/results/profiles
"""

from __future__ import annotations

import sys

from clutchjax import cli
from clutchjax.profile_optimization import Settings, clear_compiled, optimise

__all__ = ["Settings", "optimise", "main"]  # Settings, optimise: the engine's, for scripts that reach it from here


class _CompiledCache:
    """What tests/conftest.py clears between test modules (``profiles._COMPILED.clear()``);
    it forwards to :func:`clutchjax.profile_optimization.clear_compiled`."""

    @staticmethod
    def clear():
        clear_compiled()


_COMPILED = _CompiledCache()


def main(argv=None) -> int:
    """``clutchjax optimize`` with ``argv`` (default: the command line); float64 is switched
    on once, in :func:`clutchjax.cli.main`."""
    return cli.main(["optimize", *(sys.argv[1:] if argv is None else argv)])


if __name__ == "__main__":
    sys.exit(main())
