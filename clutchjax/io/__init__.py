"""Files and folders: checked reading of data files, atomic writes, records with identity and
checksum, checkpoints, state and controller files, a run's folder, batched runs with their chunks on
disk, the compilation cache. Imports only the layers below (sim, model).

The modules load on first use (``clutchjax.io.<module>`` works without importing it first).
"""

import importlib as _importlib
import importlib.util as _util


def __getattr__(name):
    if not name.startswith("_") and _util.find_spec(f"{__name__}.{name}") is not None:
        return _importlib.import_module(f".{name}", __name__)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
