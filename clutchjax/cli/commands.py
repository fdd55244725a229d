"""The commands of ``clutchjax``, in the order ``clutchjax --help`` lists them: each a module
with ``add_parser(sub)`` (its options) and ``run(args)`` (``doctor``: ``run(args,
x64_before)``), which returns the exit status. The command modules import the library inside
``run`` (and ``add_parser``), so that importing them stays light."""

from __future__ import annotations

from . import calibrate, cycle, doctor, optimize, params, plot, reproduce, sensitivity, simulate, sweep

__all__ = ["COMMANDS"]

COMMANDS = {
    "params": params,
    "simulate": simulate,
    "cycle": cycle,
    "reproduce": reproduce,
    "calibrate": calibrate,
    "optimize": optimize,
    "sweep": sweep,
    "doctor": doctor,
    "sensitivity": sensitivity,
    "plot": plot,
}
