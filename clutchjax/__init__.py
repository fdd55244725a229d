"""clutchjax: a differentiable JAX model of a high-speed dry friction clutch engagement.

The public API is what this module exports; everything else is internal.

The names are loaded on first use (PEP 562): ``import clutchjax`` itself imports neither JAX
nor NumPy, so that the command line can set up its signal handling before the heavy imports
(a Ctrl-C during them then ends cleanly), and a script pays only for what it uses.
``from clutchjax import X``, ``clutchjax.X`` and ``dir(clutchjax)`` work as with eager imports.
"""

from __future__ import annotations

import importlib
import importlib.util
import sys
import types
from typing import TYPE_CHECKING

# public name -> (module, attribute in it; None: the module itself)
_EXPORTS = {
    "BatchResult": ("batch", "BatchResult"),
    "run_batch": ("batch", "run_batch"),
    "SimConfig": ("config", "SimConfig"),
    "enable_compilation_cache": ("compile_cache", "enable_compilation_cache"),
    "StepWarning": ("driveline", "StepWarning"),
    "ThermalPlan": ("thermal", "ThermalPlan"),
    "check_step": ("driveline", "check_step"),
    "natural_periods_s": ("driveline", "natural_periods_s"),
    "thermal_plan": ("thermal", "thermal_plan"),
    "fan_load_Nm": ("fan", "fan_load_Nm"),
    "atomic_save_figure": ("files", "atomic_save_figure"),
    "atomic_save_npz": ("files", "atomic_save_npz"),
    "atomic_write_text": ("files", "atomic_write_text"),
    "load_params": ("files", "load_params"),
    "load_profile": ("files", "load_profile"),
    "params_from_dict": ("files", "params_from_dict"),
    "params_to_dict": ("files", "params_to_dict"),
    "profile_from_dict": ("files", "profile_from_dict"),
    "profile_to_dict": ("files", "profile_to_dict"),
    "remove_stale_temporaries": ("files", "remove_stale_temporaries"),
    "save_params": ("files", "save_params"),
    "save_profile": ("files", "save_profile"),
    "capacity_Nm": ("friction", "capacity_Nm"),
    "sliding_torque_Nm": ("friction", "sliding_torque_Nm"),
    "stribeck_mu": ("friction", "stribeck_mu"),
    "Constraints": ("objectives", "Constraints"),
    "MAIN_OBJECTIVES": ("objectives", "MAIN_OBJECTIVES"),
    "Objectives": ("objectives", "Objectives"),
    "chebyshev": ("objectives", "chebyshev"),
    "objectives": ("objectives", "objectives"),
    "penalty": ("objectives", "penalty"),
    "weighted_sum": ("objectives", "weighted_sum"),
    "paper": ("paper", None),
    "Clutch": ("params", "Clutch"),
    "Engine": ("params", "Engine"),
    "Fan": ("params", "Fan"),
    "ParameterError": ("params", "ParameterError"),
    "Params": ("params", "Params"),
    "Shafts": ("params", "Shafts"),
    "Thermal": ("params", "Thermal"),
    "default_params": ("params", "default_params"),
    "parameter_ranges": ("params", "parameter_ranges"),
    "parameter_table": ("params", "parameter_table"),
    "rpm_to_rad_s": ("params", "rpm_to_rad_s"),
    "validate": ("params", "validate"),
    "Bernstein": ("pressure", "Bernstein"),
    "Exponential": ("pressure", "Exponential"),
    "FAMILIES": ("pressure", "FAMILIES"),
    "FunctionProfile": ("pressure", "FunctionProfile"),
    "Linear": ("pressure", "Linear"),
    "choose_step": ("limits", "choose_step"),
    "with_step": ("limits", "with_step"),
    "check_budget": ("limits", "check_budget"),
    "Monotone": ("pressure", "Monotone"),
    "Quartic": ("pressure", "Quartic"),
    "STRATEGIES": ("pressure", "STRATEGIES"),
    "Sigmoid": ("pressure", "Sigmoid"),
    "Shifted": ("pressure", "Shifted"),
    "Tabulated": ("pressure", "Tabulated"),
    "pressure_Pa": ("pressure", "pressure_Pa"),
    "strategy": ("pressure", "strategy"),
    "simulate_hard_switch": ("reference", "simulate_hard_switch"),
    "elasticities": ("sensitivity", "elasticities"),
    "sobol_study": ("sensitivity", "sobol_study"),
    "History": ("results", "History"),
    "Metrics": ("results", "Metrics"),
    "Result": ("results", "Result"),
    "ThermalHistory": ("results", "ThermalHistory"),
    "ThermalMetrics": ("results", "ThermalMetrics"),
    "ThermalResult": ("results", "ThermalResult"),
    "rollout": ("simulate", "rollout"),
    "Simulation": ("simulate", "Simulation"),
    "State": ("state", "State"),
    "DrivelineState": ("state", "DrivelineState"),
    "initial_state": ("state", "initial_state"),
    "check_state": ("state", "check_state"),
    "save_state": ("state", "save_state"),
    "load_state": ("state", "load_state"),
    "simulate": ("simulate", "simulate"),
    "project": ("optim", "project"),
    "projected_step": ("optim", "projected_step"),
    "projected_adam": ("optim", "projected_adam"),
    "cosine_adam": ("optim", "cosine_adam"),
    "percent_change": ("optim", "percent_change"),
    "dominance_loss": ("optim", "dominance_loss"),
    "simplex_weights": ("optim", "simplex_weights"),
    "non_dominated": ("optim", "non_dominated"),
    "Checkpoint": ("checkpoint", "Checkpoint"),
    "run_identity": ("checkpoint", "run_identity"),
    "calibrate": ("calibration", "calibrate"),
    "fit_targets": ("calibration", "fit_targets"),
    "TargetFit": ("calibration", "TargetFit"),
    "compile_fit": ("calibration", "compile_fit"),
    "Targets": ("targets", "Targets"),
    "Case": ("targets", "Case"),
    "Measured": ("targets", "Measured"),
    "Free": ("targets", "Free"),
    "TARGET_METRICS": ("targets", "TARGET_METRICS"),
    "load_targets": ("targets", "load_targets"),
    "targets_from_dict": ("targets", "targets_from_dict"),
    "free_parameters": ("targets", "free_parameters"),
    "Posterior": ("posterior", "Posterior"),
    "laplace": ("posterior", "laplace"),
    "propagate": ("posterior", "propagate"),
    "sample_posterior": ("posterior", "sample"),
    "save_posterior": ("posterior", "save_posterior"),
    "load_posterior": ("posterior", "load_posterior"),
    "sweep_bands": ("posterior", "sweep_bands"),
    "identifiability_text": ("posterior", "identifiability_text"),
    "fit_quality_text": ("posterior", "fit_quality_text"),
    "write_fit": ("calibration_outputs", "write_fit"),
    "plot_fit": ("calibration_outputs", "fit_figure"),
    "RecordError": ("store", "RecordError"),
    "load_record": ("store", "load_record"),
    "record_identity": ("store", "identity"),
    "save_record": ("store", "save_record"),
    "Cycle": ("cycle", "Cycle"),
    "CycleConfig": ("cycle", "CycleConfig"),
    "CycleResult": ("cycle", "CycleResult"),
    "CycleHistory": ("cycle", "CycleHistory"),
    "CycleEnergy": ("cycle", "CycleEnergy"),
    "PhaseSummary": ("cycle", "PhaseSummary"),
    "run_cycle": ("cycle", "run_cycle"),
    "engage": ("schedule", "engage"),
    "hold": ("schedule", "hold"),
    "release": ("schedule", "release"),
    "coast": ("schedule", "coast"),
    "schedule_from_dict": ("schedule", "schedule_from_dict"),
    "plot_cycle_temperature": ("cycle_plots", "temperature_envelope"),
    "plot_cycle_engagements": ("cycle_plots", "engagements"),
    "plot_cycle_wear": ("cycle_plots", "wear_profile"),
    "write_cycle_figures": ("cycle_plots", "write_cycle_figures"),
    "write_cycle_outputs": ("cycle_outputs", "write_cycle_outputs"),
    "Phase": ("schedule", "Phase"),
    "Schedule": ("schedule", "Schedule"),
    "load_schedule": ("schedule", "load_schedule"),
    "example_schedule": ("schedule", "example_schedule"),
    "schedule_to_toml": ("schedule", "schedule_to_toml"),
    "wear_depth_m": ("wear", "wear_depth_m"),
    "write_run": ("export", "write_run"),
    "load_run": ("export", "load_run"),
    "plottable": ("export", "plottable"),
    "Run": ("export", "Run"),
    "plot_variables": ("run_plots", "plot_variables"),
    "params_in_range": ("validity", "params_in_range"),
    "params_in_range_by_field": ("validity", "params_in_range_by_field"),
    "PrecisionWarning": ("validity", "PrecisionWarning"),
    "VARIABLE_UNITS": ("results", "VARIABLE_UNITS"),
    "relative_ranges": ("sensitivity", "relative_ranges"),
    "load_ranges": ("sensitivity", "load_ranges"),
    "SobolAccuracyWarning": ("sensitivity", "SobolAccuracyWarning"),
    "run_sensitivity": ("sensitivity_outputs", "run_sensitivity"),
    "profile_pytree": ("pressure", "profile_pytree"),
    "RecompileWarning": ("params", "RecompileWarning"),
    "set_param": ("params", "set_param"),
    "get_param": ("params", "get_param"),
    "engagements_to_limit": ("wear", "engagements_to_limit"),
    "Actuator": ("control", "Actuator"),
    "ControlState": ("control", "ControlState"),
    "OpenLoop": ("control", "OpenLoop"),
    "SlipPI": ("control", "SlipPI"),
    "CONTROLLERS": ("control", "CONTROLLERS"),
    "slip_reference_rad_s": ("control", "slip_reference_rad_s"),
    "save_controller": ("control", "save_controller"),
    "load_controller": ("control", "load_controller"),
    "check_controller": ("control", "check_controller"),
    "Uncertainty": ("uncertainty", "Uncertainty"),
    "Spread": ("uncertainty", "Spread"),
    "default_uncertainty": ("uncertainty", "default_uncertainty"),
    "load_uncertainty": ("uncertainty", "load_uncertainty"),
    "uncertainty_from_dict": ("uncertainty", "uncertainty_from_dict"),
    "sample_params": ("uncertainty", "sample_params"),
    "sample_member": ("uncertainty", "member"),
    "check_disjoint": ("uncertainty", "check_disjoint"),
    "RobustSettings": ("robust", "RobustSettings"),
    "robust_loss": ("robust", "robust_loss"),
    "design_all": ("robust", "design_all"),
    "monte_carlo": ("robust", "monte_carlo"),
    "control_study": ("robust", "study"),
    "monte_carlo_table": ("control_outputs", "monte_carlo_table"),
    "monte_carlo_markdown": ("control_outputs", "monte_carlo_markdown"),
    "plot_mc_distributions": ("control_outputs", "distributions_figure"),
    "plot_mc_histories": ("control_outputs", "histories_figure"),
}

__all__ = sorted(_EXPORTS)


def __getattr__(name):
    if name == "__version__":
        from importlib.metadata import PackageNotFoundError, version

        try:
            value = version("clutchjax")
        except PackageNotFoundError:  # running from a source tree that is not installed
            value = "0.0.0+unknown"
    elif name in _EXPORTS:
        module, attr = _EXPORTS[name]
        value = importlib.import_module(f".{module}", __name__)
        if attr is not None:
            value = getattr(value, attr)
    elif not name.startswith("_") and importlib.util.find_spec(f"{__name__}.{name}") is not None:
        value = importlib.import_module(f".{name}", __name__)  # a submodule (clutchjax.files, ...), as eager imports made them attributes
    else:
        raise AttributeError(f"module 'clutchjax' has no attribute {name!r}")
    globals()[name] = value  # later look-ups do not come here again
    return value


def __dir__():
    return sorted(set(globals()) | set(_EXPORTS) | {"__version__"})


class _Package(types.ModuleType):
    def __setattr__(self, name, value):
        # Importing a submodule sets it as an attribute of the package. Where a public
        # function has its module's name (``simulate``, ``objectives``), the function stays
        # what ``clutchjax.<name>`` means, as it did with eager imports.
        if isinstance(value, types.ModuleType) and _EXPORTS.get(name, (None, None))[1] is not None:
            return
        super().__setattr__(name, value)


sys.modules[__name__].__class__ = _Package


if TYPE_CHECKING:  # the same names, eagerly, for type checkers and IDEs
    from . import paper as paper
    from .batch import BatchResult as BatchResult
    from .batch import run_batch as run_batch
    from .calibration import TargetFit as TargetFit
    from .calibration import calibrate as calibrate
    from .calibration import compile_fit as compile_fit
    from .calibration import fit_targets as fit_targets
    from .calibration_outputs import fit_figure as plot_fit  # noqa: F401
    from .calibration_outputs import write_fit as write_fit
    from .checkpoint import Checkpoint as Checkpoint
    from .checkpoint import run_identity as run_identity
    from .compile_cache import enable_compilation_cache as enable_compilation_cache
    from .config import SimConfig as SimConfig
    from .control import CONTROLLERS as CONTROLLERS
    from .control import Actuator as Actuator
    from .control import ControlState as ControlState
    from .control import OpenLoop as OpenLoop
    from .control import SlipPI as SlipPI
    from .control import check_controller as check_controller
    from .control import load_controller as load_controller
    from .control import save_controller as save_controller
    from .control import slip_reference_rad_s as slip_reference_rad_s
    from .control_outputs import distributions_figure as plot_mc_distributions  # noqa: F401
    from .control_outputs import histories_figure as plot_mc_histories  # noqa: F401
    from .control_outputs import monte_carlo_markdown as monte_carlo_markdown
    from .control_outputs import monte_carlo_table as monte_carlo_table
    from .cycle import Cycle as Cycle
    from .cycle import CycleConfig as CycleConfig
    from .cycle import CycleEnergy as CycleEnergy
    from .cycle import CycleHistory as CycleHistory
    from .cycle import CycleResult as CycleResult
    from .cycle import PhaseSummary as PhaseSummary
    from .cycle import run_cycle as run_cycle
    from .cycle_outputs import write_cycle_outputs as write_cycle_outputs
    from .cycle_plots import engagements as plot_cycle_engagements  # noqa: F401
    from .cycle_plots import temperature_envelope as plot_cycle_temperature  # noqa: F401
    from .cycle_plots import wear_profile as plot_cycle_wear  # noqa: F401
    from .cycle_plots import write_cycle_figures as write_cycle_figures
    from .driveline import StepWarning as StepWarning
    from .driveline import check_step as check_step
    from .driveline import natural_periods_s as natural_periods_s
    from .export import Run as Run
    from .export import load_run as load_run
    from .export import plottable as plottable
    from .export import write_run as write_run
    from .fan import fan_load_Nm as fan_load_Nm
    from .files import atomic_save_figure as atomic_save_figure
    from .files import atomic_save_npz as atomic_save_npz
    from .files import atomic_write_text as atomic_write_text
    from .files import load_params as load_params
    from .files import load_profile as load_profile
    from .files import params_from_dict as params_from_dict
    from .files import params_to_dict as params_to_dict
    from .files import profile_from_dict as profile_from_dict
    from .files import profile_to_dict as profile_to_dict
    from .files import remove_stale_temporaries as remove_stale_temporaries
    from .files import save_params as save_params
    from .files import save_profile as save_profile
    from .friction import capacity_Nm as capacity_Nm
    from .friction import sliding_torque_Nm as sliding_torque_Nm
    from .friction import stribeck_mu as stribeck_mu
    from .limits import check_budget as check_budget
    from .limits import choose_step as choose_step
    from .limits import with_step as with_step
    from .objectives import MAIN_OBJECTIVES as MAIN_OBJECTIVES
    from .objectives import Constraints as Constraints
    from .objectives import Objectives as Objectives
    from .objectives import chebyshev as chebyshev
    from .objectives import objectives as objectives
    from .objectives import penalty as penalty
    from .objectives import weighted_sum as weighted_sum
    from .optim import cosine_adam as cosine_adam
    from .optim import dominance_loss as dominance_loss
    from .optim import non_dominated as non_dominated
    from .optim import percent_change as percent_change
    from .optim import project as project
    from .optim import projected_adam as projected_adam
    from .optim import projected_step as projected_step
    from .optim import simplex_weights as simplex_weights
    from .params import Clutch as Clutch
    from .params import Engine as Engine
    from .params import Fan as Fan
    from .params import ParameterError as ParameterError
    from .params import Params as Params
    from .params import RecompileWarning as RecompileWarning
    from .params import Shafts as Shafts
    from .params import Thermal as Thermal
    from .params import default_params as default_params
    from .params import get_param as get_param
    from .params import parameter_ranges as parameter_ranges
    from .params import parameter_table as parameter_table
    from .params import rpm_to_rad_s as rpm_to_rad_s
    from .params import set_param as set_param
    from .params import validate as validate
    from .posterior import Posterior as Posterior
    from .posterior import fit_quality_text as fit_quality_text
    from .posterior import identifiability_text as identifiability_text
    from .posterior import laplace as laplace
    from .posterior import load_posterior as load_posterior
    from .posterior import propagate as propagate
    from .posterior import sample as sample_posterior  # noqa: F401
    from .posterior import save_posterior as save_posterior
    from .posterior import sweep_bands as sweep_bands
    from .pressure import FAMILIES as FAMILIES
    from .pressure import STRATEGIES as STRATEGIES
    from .pressure import Bernstein as Bernstein
    from .pressure import Exponential as Exponential
    from .pressure import FunctionProfile as FunctionProfile
    from .pressure import Linear as Linear
    from .pressure import Monotone as Monotone
    from .pressure import Quartic as Quartic
    from .pressure import Shifted as Shifted
    from .pressure import Sigmoid as Sigmoid
    from .pressure import Tabulated as Tabulated
    from .pressure import pressure_Pa as pressure_Pa
    from .pressure import profile_pytree as profile_pytree
    from .pressure import strategy as strategy
    from .reference import simulate_hard_switch as simulate_hard_switch
    from .results import VARIABLE_UNITS as VARIABLE_UNITS
    from .results import History as History
    from .results import Metrics as Metrics
    from .results import Result as Result
    from .results import ThermalHistory as ThermalHistory
    from .results import ThermalMetrics as ThermalMetrics
    from .results import ThermalResult as ThermalResult
    from .robust import RobustSettings as RobustSettings
    from .robust import design_all as design_all
    from .robust import monte_carlo as monte_carlo
    from .robust import robust_loss as robust_loss
    from .robust import study as control_study  # noqa: F401
    from .run_plots import plot_variables as plot_variables
    from .schedule import Phase as Phase
    from .schedule import Schedule as Schedule
    from .schedule import coast as coast
    from .schedule import engage as engage
    from .schedule import example_schedule as example_schedule
    from .schedule import hold as hold
    from .schedule import load_schedule as load_schedule
    from .schedule import release as release
    from .schedule import schedule_from_dict as schedule_from_dict
    from .schedule import schedule_to_toml as schedule_to_toml
    from .sensitivity import SobolAccuracyWarning as SobolAccuracyWarning
    from .sensitivity import elasticities as elasticities
    from .sensitivity import load_ranges as load_ranges
    from .sensitivity import relative_ranges as relative_ranges
    from .sensitivity import sobol_study as sobol_study
    from .sensitivity_outputs import run_sensitivity as run_sensitivity
    from .simulate import Simulation as Simulation
    from .simulate import rollout as rollout
    from .simulate import simulate as simulate
    from .state import DrivelineState as DrivelineState
    from .state import State as State
    from .state import check_state as check_state
    from .state import initial_state as initial_state
    from .state import load_state as load_state
    from .state import save_state as save_state
    from .store import RecordError as RecordError
    from .store import identity as record_identity  # noqa: F401
    from .store import load_record as load_record
    from .store import save_record as save_record
    from .targets import TARGET_METRICS as TARGET_METRICS
    from .targets import Case as Case
    from .targets import Free as Free
    from .targets import Measured as Measured
    from .targets import Targets as Targets
    from .targets import free_parameters as free_parameters
    from .targets import load_targets as load_targets
    from .targets import targets_from_dict as targets_from_dict
    from .thermal import ThermalPlan as ThermalPlan
    from .thermal import thermal_plan as thermal_plan
    from .uncertainty import Spread as Spread
    from .uncertainty import Uncertainty as Uncertainty
    from .uncertainty import check_disjoint as check_disjoint
    from .uncertainty import default_uncertainty as default_uncertainty
    from .uncertainty import load_uncertainty as load_uncertainty
    from .uncertainty import member as sample_member  # noqa: F401
    from .uncertainty import sample_params as sample_params
    from .uncertainty import uncertainty_from_dict as uncertainty_from_dict
    from .validity import PrecisionWarning as PrecisionWarning
    from .validity import params_in_range as params_in_range
    from .validity import params_in_range_by_field as params_in_range_by_field
    from .wear import engagements_to_limit as engagements_to_limit
    from .wear import wear_depth_m as wear_depth_m
