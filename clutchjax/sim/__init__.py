"""The simulation: ``Simulation``/``simulate``/``rollout`` (the scan around the model's steps), what a
run returns, the metric table, the bounds checked before work, the independent reference and the
objectives. Imports only :mod:`clutchjax.model`.

The modules load on first use (``clutchjax.sim.<module>`` works without importing it first).
"""

import importlib as _importlib
import importlib.util as _util


def __getattr__(name):
    if not name.startswith("_") and _util.find_spec(f"{__name__}.{name}") is not None:
        return _importlib.import_module(f".{name}", __name__)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
