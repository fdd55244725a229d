"""``clutchjax params``: the default parameters, or a parameter file merged over them (no
model is run)."""

from __future__ import annotations

from .parser import HelpFormatter

__all__ = ["add_parser", "run"]


def add_parser(sub):
    """``params``' options."""
    p = sub.add_parser("params", help="print the default parameters (TOML, or JSON with --format json)", formatter_class=HelpFormatter)
    p.add_argument("--format", choices=("toml", "json"), default="toml", help="output format: toml (with each value's unit and source) or json (default toml)")
    p.add_argument("--params", metavar="FILE", help="print this parameter file merged over the defaults instead (default: the built-in set)")
    return p


def run(args):
    """``clutchjax params``: the parameter set as TOML (each value's unit and source) or JSON."""
    from ..io.files import load_params, params_to_json, params_to_toml
    from ..model.params import default_params

    params = load_params(args.params) if args.params else default_params()
    print(params_to_json(params) if args.format == "json" else params_to_toml(params), end="" if args.format == "toml" else "\n")
    return 0
