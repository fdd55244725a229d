"""``clutchjax plot``: variables of runs written by ``clutchjax simulate --out``
(:func:`clutchjax.report.run_plots.plot_variables`); nothing is simulated."""

from __future__ import annotations

from pathlib import Path

from .parser import HelpFormatter

__all__ = ["add_parser", "run"]


def add_parser(sub):
    """``plot``'s arguments."""
    p = sub.add_parser(
        "plot",
        help="plot variables of runs written by clutchjax simulate --out",
        description="Arguments that are folders holding a run.json are runs (from clutchjax simulate --out DIR); the others are the names of "
        "the variables to plot (--list shows them). Nothing is simulated.",
        formatter_class=HelpFormatter,
    )
    p.add_argument("items", nargs="*", metavar="RUN|VAR", help="run folders, then variable names (default: none)")
    p.add_argument("--png", metavar="FILE", default=None, help="the figure's file (default: <first run>/plot_<var1>[_<var2>...].png)")
    p.add_argument("--list", action="store_true", help="print the plottable variables of the runs (name and unit) and exit")
    p.add_argument(
        "--units",
        metavar="UNIT[,UNIT...]",
        default=None,
        help="show speeds, pressures or energies in these units: rpm or rad/s, MPa, bar or Pa, kJ or J (default: rad/s, MPa, J)",
    )
    return p


def _is_run_folder(text) -> bool:
    """Whether ``text`` names a run folder (one holding a run.json)."""
    path = Path(text)
    return path.is_dir() and (path / "run.json").is_file()


def _name_unit_pairs(items):
    """``(name, unit)`` of what :func:`clutchjax.io.export.plottable` returns: a mapping name ->
    unit, or a sequence of pairs, of ``{"name", "unit"}`` mappings or of names."""
    if isinstance(items, dict):
        return [(k, v if isinstance(v, str) else (v.get("unit", "") if isinstance(v, dict) else "")) for k, v in items.items()]
    pairs = []
    for item in items:
        if isinstance(item, dict):
            pairs.append((item.get("name", ""), item.get("unit", "")))
        elif isinstance(item, (list, tuple)):
            pairs.append((item[0], item[1] if len(item) > 1 else ""))
        else:
            pairs.append((item, ""))
    return pairs


def run(args):
    """``clutchjax plot RUN [RUN ...] VAR [VAR ...]``: no model is run."""
    from ..io.files import check_output_file
    from ..model.params import ParameterError

    runs = [Path(a) for a in args.items if _is_run_folder(a)]
    names = [a for a in args.items if not _is_run_folder(a)]
    if not runs:
        missing = next((a for a in names if Path(a).is_dir()), None)
        why = f" ({missing} has no run.json)" if missing else ""
        raise ParameterError(f"no run folder given{why}: pass folders written by clutchjax simulate --out DIR")
    from ..io.export import plottable

    if args.list:
        if names:
            raise ParameterError(f"--list takes run folders only, not {names[0]!r}")
        for run in runs:
            if len(runs) > 1:
                print(f"{run}:")
            for name, unit in _name_unit_pairs(plottable(run)):
                print(f"{name}  {unit}")
        return 0
    if not names:
        raise ParameterError("no variable given: name one or more after the run folders (--list shows them)")
    png = Path(args.png) if args.png else runs[0] / f"plot_{'_'.join(names)}.png"
    check_output_file(png, "--png")
    from ..report.run_plots import plot_variables

    units = None if args.units is None else [u.strip() for u in args.units.split(",") if u.strip()]
    written = plot_variables(runs, names, png, units=units)
    print(f"clutchjax plot: wrote {written}")
    return 0
