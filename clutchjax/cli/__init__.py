"""The command line (``clutchjax``, ``python -m clutchjax``)."""

from . import main as _main

globals().update({k: v for k, v in vars(_main).items() if not k.startswith("__")})
