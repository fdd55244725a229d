"""The installed package's version, for manifests, records and ``--version``."""

from __future__ import annotations

from functools import cache


@cache
def package_version() -> str:
    """The version of the installed ``clutchjax`` distribution (``0.0.0+unknown`` in a source
    tree that is not installed)."""
    from importlib.metadata import PackageNotFoundError, version

    try:
        return version("clutchjax")
    except PackageNotFoundError:
        return "0.0.0+unknown"
