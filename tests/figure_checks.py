"""Checks that every figure the tests draw must pass (applied to each figure the tests save,
and to each pyplot figure still open at the end of a figure test): two labelled curves that
coincide within the line width carry a "coincides with" note or distinct styles, and no
data point lies beyond the axes without a mark saying so."""

from __future__ import annotations

import numpy as np

# words or arrows with which a figure says that data lie beyond its axes
CLIP_MARKS = ("▲", "▼", "▶", "◀", "clipped", "beyond", "outside", "off scale", "off the axis")


def _curves(ax):
    out = []
    for ln in ax.get_lines():
        x = np.asarray(ln.get_xdata(), dtype=float).ravel()
        y = np.asarray(ln.get_ydata(), dtype=float).ravel()
        if ln.get_visible() and x.size > 1 and x.size == y.size:
            out.append((ln, x, y))
    return out


def _style(ln):
    return (ln.get_linestyle(), ln.get_marker() if ln.get_marker() not in (None, "None", "", " ") else None)


def _coincide_px(ax, a, b) -> float:
    """The largest vertical distance [pixels] between curves a and b over their common x."""
    (_, xa, ya), (_, xb, yb) = a, b
    lo, hi = max(np.nanmin(xa), np.nanmin(xb)), min(np.nanmax(xa), np.nanmax(xb))
    if not hi > lo:
        return np.inf
    x = np.linspace(lo, hi, 400)
    order_a, order_b = np.argsort(xa), np.argsort(xb)
    if np.any(np.diff(xa[order_a]) == 0) or np.any(np.diff(xb[order_b]) == 0):
        return np.inf  # not a function of x (a histogram's steps, a vertical segment)
    ia = np.interp(x, xa[order_a], ya[order_a])
    ib = np.interp(x, xb[order_b], yb[order_b])
    pa = ax.transData.transform(np.column_stack([x, ia]))
    pb = ax.transData.transform(np.column_stack([x, ib]))
    return float(np.nanmax(np.abs(pa[:, 1] - pb[:, 1])))


def problems(fig) -> list[str]:
    """What is wrong with ``fig`` (empty when nothing is)."""
    found = []
    for ax in fig.axes:
        ax.get_xlim(), ax.get_ylim()  # settle the autoscaled limits
        curves = _curves(ax)
        labelled = [c for c in curves if not c[0].get_label().startswith("_")]
        for i in range(1, len(labelled)):
            for j in range(i):
                a, b = labelled[i], labelled[j]
                if _style(a[0]) != _style(b[0]):
                    continue
                width_px = max(a[0].get_linewidth(), b[0].get_linewidth()) * fig.dpi / 72.0
                if _coincide_px(ax, a, b) <= width_px:
                    la, lb = a[0].get_label(), b[0].get_label()
                    if "coincides with" not in la and "coincides with" not in lb:
                        found.append(f"{ax.get_title()!r}: {la!r} lies on {lb!r} in the same style, with no note")
        (x0, x1), (y0, y1) = sorted(ax.get_xlim()), sorted(ax.get_ylim())
        texts = " ".join(t.get_text() for t in ax.texts) + " " + " ".join(c[0].get_label() for c in labelled)
        marked = any(m in texts for m in CLIP_MARKS)
        for ln, x, y in curves:
            if not ln.get_clip_on():
                continue
            inside_x = (x >= x0) & (x <= x1) & np.isfinite(y)
            tol = 1e-9 * max(abs(y0), abs(y1), 1.0)
            beyond = inside_x & ((y > y1 + tol) | (y < y0 - tol))
            if beyond.any() and not marked:
                found.append(f"{ax.get_title()!r}: {int(beyond.sum())} points of {ln.get_label()!r} lie beyond the y-axis [{y0:.4g}, {y1:.4g}] with no mark")
    return found


def assert_readable(fig) -> None:
    bad = problems(fig)
    assert not bad, "\n".join(bad)
