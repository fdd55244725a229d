"""Which plotted series lie on one another: the test behind every figure's "coincides with …"
note (:mod:`clutchjax.report.plots` for the lines of an axes, :mod:`clutchjax.report.control_outputs`
for the designs of the control study). No plotting here, so that a module may ask without
importing matplotlib."""

from __future__ import annotations

import numpy as np

__all__ = ["COINCIDE_REL", "coinciding"]

COINCIDE_REL = 0.01  #: series closer than this fraction of the panel's data range "coincide"


def coinciding(ys: dict, tolerance: float, xs: dict | None = None) -> dict:
    """``{name: (earlier name, max |Δ|)}`` for each series of ``ys`` (in their order) that
    lies within ``tolerance`` (in the series' unit) of an earlier one: the first such.

    Without ``xs`` the series are compared value by value, and two of different shapes (or
    empty) never coincide; with ``xs`` (the abscissae, keyed as ``ys``) an earlier series on
    other abscissae is interpolated onto the later one's."""
    names = list(ys)
    found = {}
    for i in range(1, len(names)):
        yi = np.asarray(ys[names[i]], float)
        for j in range(i):
            yj = np.asarray(ys[names[j]], float)
            if xs is not None:
                xi, xj = np.asarray(xs[names[i]], float), np.asarray(xs[names[j]], float)
                if not (xi.shape == xj.shape and np.array_equal(xi, xj)):
                    yj = np.interp(xi, xj, yj)
            if yi.shape != yj.shape or not yi.size:
                continue
            d = float(np.nanmax(np.abs(yi - yj)))
            if d <= tolerance:
                found[names[i]] = (names[j], d)
                break
    return found
