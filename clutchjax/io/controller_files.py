"""Controller files: a controller (:mod:`clutchjax.model.control`) as JSON, validated on the
way in (format ``clutchjax-controller/1``).
"""

from __future__ import annotations

import json
import math
import os
from pathlib import Path

import numpy as np

from ..model.control import CONTROLLER_FORMAT, CONTROLLERS, Actuator, OpenLoop, SlipPI, check_controller
from ..model.params import ParameterError, check_scalar
from .files import atomic_write_text, json_ready, profile_from_dict, profile_to_dict, read_data_file

__all__ = ["controller_to_dict", "controller_from_dict", "save_controller", "load_controller"]


def controller_to_dict(controller, pressure_max_Pa=None, note: str = "", **extra) -> dict:
    """A JSON-ready description of ``controller`` (readable by :func:`controller_from_dict`)."""
    check_controller(controller)
    act = controller.actuator
    out = {
        "format": CONTROLLER_FORMAT,
        "controller": controller.name,
        "actuator": {"time_constant_s": float(act.time_constant_s), "rate_limit_Pa_s": float(act.rate_limit_Pa_s)},
    }
    if isinstance(controller, OpenLoop):
        out["profile"] = profile_to_dict(controller.profile, pressure_max_Pa)
    else:
        out["feedforward"] = profile_to_dict(controller.feedforward, pressure_max_Pa)
        out["gain_Pa_s_rad"] = float(controller.gain_Pa_s_rad)
        out["integral_gain_Pa_rad"] = float(controller.integral_gain_Pa_rad)
        out["reference"] = [float(x) for x in np.ravel(controller.reference)]
        out["lockup_time_s"] = float(controller.lockup_time_s)
        out["reference_start"] = float(controller.reference_start)
    if note:
        out["note"] = note
    out.update(extra)
    return json_ready(out)


def controller_from_dict(data: dict, source: str = "controller"):
    """The controller a :func:`controller_to_dict` dictionary describes (validated)."""
    if not isinstance(data, dict):
        raise ParameterError(f"{source}: a controller file must hold a JSON object, got {type(data).__name__}")
    if data.get("format") != CONTROLLER_FORMAT:
        raise ParameterError(f"{source}: 'format' = {data.get('format')!r}; valid: {CONTROLLER_FORMAT!r}")
    kind = data.get("controller")
    if kind not in CONTROLLERS:
        raise ParameterError(f"{source}: 'controller' = {kind!r} must be one of {', '.join(CONTROLLERS)}")
    act = data.get("actuator")
    if not isinstance(act, dict):
        raise ParameterError(f"{source}: 'actuator' must be an object with time_constant_s and rate_limit_Pa_s")
    # no rate limit is written as null (JSON has no infinity)
    rate = math.inf if act.get("rate_limit_Pa_s", 0.0) is None else check_scalar(f"{source}: 'rate_limit_Pa_s'", act.get("rate_limit_Pa_s"))
    actuator = Actuator(check_scalar(f"{source}: 'time_constant_s'", act.get("time_constant_s")), rate)
    if kind == "open-loop":
        controller = OpenLoop(profile_from_dict(data.get("profile"), f"{source}: profile"), actuator)
    else:
        ref = data.get("reference")
        if not isinstance(ref, list) or not all(isinstance(x, (int, float)) and not isinstance(x, bool) for x in ref):
            raise ParameterError(f"{source}: 'reference' = {ref!r} must be a list of numbers in [0, 1]")
        controller = SlipPI(
            profile_from_dict(data.get("feedforward"), f"{source}: feedforward"),
            check_scalar(f"{source}: 'gain_Pa_s_rad'", data.get("gain_Pa_s_rad")),
            check_scalar(f"{source}: 'integral_gain_Pa_rad'", data.get("integral_gain_Pa_rad")),
            np.asarray(ref, dtype=float),
            check_scalar(f"{source}: 'lockup_time_s'", data.get("lockup_time_s")),
            actuator,
            check_scalar(f"{source}: 'reference_start'", data.get("reference_start")) if "reference_start" in data else 0.0,
        )
    check_controller(controller, source)
    return controller


def save_controller(controller, path: str | os.PathLike, pressure_max_Pa=None, note: str = "", **extra) -> Path:
    """Write ``controller`` to a JSON controller file, atomically."""
    return atomic_write_text(path, json.dumps(controller_to_dict(controller, pressure_max_Pa, note, **extra), indent=1) + "\n")


def load_controller(path: str | os.PathLike):
    """Read a JSON controller file written by :func:`save_controller` (or by hand).

    Raises:
        ParameterError: a missing or unreadable file, or invalid content (naming the file
            and the field)."""
    path = Path(path)
    if not path.exists() and not path.is_symlink():
        raise ParameterError(f"controller file {str(path)!r}: no such file")
    # the checked reader of every data file: a regular file, a size limit, UTF-8, bounded
    # nesting and integer digits (a FIFO had hung, /dev/zero filled the memory)
    data = read_data_file(path, "controller file", "json", needs=4)
    return controller_from_dict(data, source=f"controller file {str(path)!r}")
