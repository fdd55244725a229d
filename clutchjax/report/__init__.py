"""What the commands write for people: every figure and every Markdown/CSV table, and the jobs that
write them (reproduction, the optimisation summary, the control study). Imports only the layers
below (studies, io, sim, model).

The modules load on first use (``clutchjax.report.<module>`` works without importing it first).
"""

import importlib as _importlib
import importlib.util as _util


def __getattr__(name):
    if not name.startswith("_") and _util.find_spec(f"{__name__}.{name}") is not None:
        return _importlib.import_module(f".{name}", __name__)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
