"""The model: parameters and configuration, the physics (friction, fan, engine, wear, pressure profiles,
actuator and controllers), the state, one driveline step, one thermal step, the running metrics and
the range check. Imports nothing else of clutchjax.

The modules load on first use (``clutchjax.model.<module>`` works without importing it first).
"""

import importlib as _importlib
import importlib.util as _util


def __getattr__(name):
    if not name.startswith("_") and _util.find_spec(f"{__name__}.{name}") is not None:
        return _importlib.import_module(f".{name}", __name__)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
