"""The studies built on a simulation: optimisation helpers, profile optimisation, sensitivity, duty
cycles, calibration (targets, the paper's numbers, the fit, the posterior), robust control.
Imports only the layers below (io, sim, model).

The modules load on first use (``clutchjax.studies.<module>`` works without importing it first).
"""

import importlib as _importlib
import importlib.util as _util


def __getattr__(name):
    if not name.startswith("_") and _util.find_spec(f"{__name__}.{name}") is not None:
        return _importlib.import_module(f".{name}", __name__)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
