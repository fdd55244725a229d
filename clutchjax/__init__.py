"""clutchjax: a differentiable JAX model of a high-speed dry friction clutch engagement.

The public API is what this module exports; everything else is internal.

The names are loaded on first use (PEP 562): ``import clutchjax`` itself imports neither JAX
nor NumPy, so that the command line can set up its signal handling before the heavy imports
(a Ctrl-C during them then ends cleanly), and a script pays only for what it uses.
``from clutchjax import X``, ``clutchjax.X`` and ``dir(clutchjax)`` work as with eager imports.
"""

from __future__ import annotations

import importlib
import importlib.abc
import importlib.machinery
import importlib.util
import sys
import types
from typing import TYPE_CHECKING

# public name -> (module, attribute in it; None: the module itself)
_EXPORTS = {
    "BatchResult": ("io.batch", "BatchResult"),
    "run_batch": ("io.batch", "run_batch"),
    "SimConfig": ("model.config", "SimConfig"),
    "enable_compilation_cache": ("io.compile_cache", "enable_compilation_cache"),
    "StepWarning": ("model.driveline", "StepWarning"),
    "ThermalPlan": ("model.thermal", "ThermalPlan"),
    "check_step": ("model.driveline", "check_step"),
    "natural_periods_s": ("model.driveline", "natural_periods_s"),
    "thermal_plan": ("model.thermal", "thermal_plan"),
    "fan_load_Nm": ("model.fan", "fan_load_Nm"),
    "atomic_save_figure": ("io.files", "atomic_save_figure"),
    "atomic_save_npz": ("io.files", "atomic_save_npz"),
    "atomic_write_text": ("io.files", "atomic_write_text"),
    "load_params": ("io.files", "load_params"),
    "load_profile": ("io.files", "load_profile"),
    "params_from_dict": ("io.files", "params_from_dict"),
    "params_to_dict": ("io.files", "params_to_dict"),
    "profile_from_dict": ("io.files", "profile_from_dict"),
    "profile_to_dict": ("io.files", "profile_to_dict"),
    "remove_stale_temporaries": ("io.files", "remove_stale_temporaries"),
    "save_params": ("io.files", "save_params"),
    "save_profile": ("io.files", "save_profile"),
    "capacity_Nm": ("model.friction", "capacity_Nm"),
    "sliding_torque_Nm": ("model.friction", "sliding_torque_Nm"),
    "stribeck_mu": ("model.friction", "stribeck_mu"),
    "Constraints": ("sim.objectives", "Constraints"),
    "MAIN_OBJECTIVES": ("sim.objectives", "MAIN_OBJECTIVES"),
    "Objectives": ("sim.objectives", "Objectives"),
    "chebyshev": ("sim.objectives", "chebyshev"),
    "objectives": ("sim.objectives", "objectives"),
    "penalty": ("sim.objectives", "penalty"),
    "weighted_sum": ("sim.objectives", "weighted_sum"),
    "paper": ("studies.paper", None),
    "Clutch": ("model.params", "Clutch"),
    "Engine": ("model.params", "Engine"),
    "Fan": ("model.params", "Fan"),
    "ParameterError": ("model.params", "ParameterError"),
    "Params": ("model.params", "Params"),
    "Shafts": ("model.params", "Shafts"),
    "Thermal": ("model.params", "Thermal"),
    "default_params": ("model.params", "default_params"),
    "parameter_ranges": ("model.params", "parameter_ranges"),
    "parameter_table": ("model.params", "parameter_table"),
    "rpm_to_rad_s": ("model.params", "rpm_to_rad_s"),
    "validate": ("model.params", "validate"),
    "Bernstein": ("model.pressure", "Bernstein"),
    "Exponential": ("model.pressure", "Exponential"),
    "FAMILIES": ("model.pressure", "FAMILIES"),
    "FunctionProfile": ("model.pressure", "FunctionProfile"),
    "Linear": ("model.pressure", "Linear"),
    "choose_step": ("sim.limits", "choose_step"),
    "with_step": ("sim.limits", "with_step"),
    "check_budget": ("sim.limits", "check_budget"),
    "Monotone": ("model.pressure", "Monotone"),
    "Quartic": ("model.pressure", "Quartic"),
    "STRATEGIES": ("model.pressure", "STRATEGIES"),
    "Sigmoid": ("model.pressure", "Sigmoid"),
    "Shifted": ("model.pressure", "Shifted"),
    "Tabulated": ("model.pressure", "Tabulated"),
    "pressure_Pa": ("model.pressure", "pressure_Pa"),
    "strategy": ("model.pressure", "strategy"),
    "simulate_hard_switch": ("sim.reference", "simulate_hard_switch"),
    "elasticities": ("studies.sensitivity", "elasticities"),
    "sobol_study": ("studies.sensitivity", "sobol_study"),
    "History": ("sim.results", "History"),
    "Metrics": ("sim.results", "Metrics"),
    "Result": ("sim.results", "Result"),
    "ThermalHistory": ("sim.results", "ThermalHistory"),
    "ThermalMetrics": ("sim.results", "ThermalMetrics"),
    "ThermalResult": ("sim.results", "ThermalResult"),
    "rollout": ("sim.simulate", "rollout"),
    "Simulation": ("sim.simulate", "Simulation"),
    "State": ("model.state", "State"),
    "DrivelineState": ("model.state", "DrivelineState"),
    "initial_state": ("model.state", "initial_state"),
    "check_state": ("model.state", "check_state"),
    "save_state": ("io.state_files", "save_state"),
    "load_state": ("io.state_files", "load_state"),
    "simulate": ("sim.simulate", "simulate"),
    "project": ("studies.optim", "project"),
    "projected_step": ("studies.optim", "projected_step"),
    "projected_adam": ("studies.optim", "projected_adam"),
    "cosine_adam": ("studies.optim", "cosine_adam"),
    "percent_change": ("studies.optim", "percent_change"),
    "dominance_loss": ("studies.optim", "dominance_loss"),
    "simplex_weights": ("studies.optim", "simplex_weights"),
    "non_dominated": ("studies.optim", "non_dominated"),
    "Checkpoint": ("io.checkpoint", "Checkpoint"),
    "run_identity": ("io.checkpoint", "run_identity"),
    "calibrate": ("studies.calibration", "calibrate"),
    "fit_targets": ("studies.calibration", "fit_targets"),
    "TargetFit": ("studies.calibration", "TargetFit"),
    "compile_fit": ("studies.calibration", "compile_fit"),
    "Targets": ("studies.targets", "Targets"),
    "Case": ("studies.targets", "Case"),
    "Measured": ("studies.targets", "Measured"),
    "Free": ("studies.targets", "Free"),
    "TARGET_METRICS": ("studies.targets", "TARGET_METRICS"),
    "load_targets": ("studies.targets", "load_targets"),
    "targets_from_dict": ("studies.targets", "targets_from_dict"),
    "free_parameters": ("studies.targets", "free_parameters"),
    "Posterior": ("studies.posterior", "Posterior"),
    "laplace": ("studies.posterior", "laplace"),
    "propagate": ("studies.posterior", "propagate"),
    "sample_posterior": ("studies.posterior", "sample"),
    "save_posterior": ("studies.posterior", "save_posterior"),
    "load_posterior": ("studies.posterior", "load_posterior"),
    "sweep_bands": ("studies.posterior", "sweep_bands"),
    "identifiability_text": ("studies.posterior", "identifiability_text"),
    "fit_quality_text": ("studies.posterior", "fit_quality_text"),
    "write_fit": ("report.calibration_outputs", "write_fit"),
    "plot_fit": ("report.calibration_outputs", "fit_figure"),
    "RecordError": ("io.store", "RecordError"),
    "load_record": ("io.store", "load_record"),
    "record_identity": ("io.store", "identity"),
    "save_record": ("io.store", "save_record"),
    "Cycle": ("studies.cycle", "Cycle"),
    "CycleConfig": ("studies.cycle", "CycleConfig"),
    "CycleResult": ("studies.cycle", "CycleResult"),
    "CycleHistory": ("studies.cycle", "CycleHistory"),
    "CycleEnergy": ("studies.cycle", "CycleEnergy"),
    "PhaseSummary": ("studies.cycle", "PhaseSummary"),
    "run_cycle": ("studies.cycle", "run_cycle"),
    "engage": ("studies.schedule", "engage"),
    "hold": ("studies.schedule", "hold"),
    "release": ("studies.schedule", "release"),
    "coast": ("studies.schedule", "coast"),
    "schedule_from_dict": ("studies.schedule", "schedule_from_dict"),
    "plot_cycle_temperature": ("report.cycle_plots", "temperature_envelope"),
    "plot_cycle_engagements": ("report.cycle_plots", "engagements"),
    "plot_cycle_wear": ("report.cycle_plots", "wear_profile"),
    "write_cycle_figures": ("report.cycle_plots", "write_cycle_figures"),
    "write_cycle_outputs": ("report.cycle_outputs", "write_cycle_outputs"),
    "Phase": ("studies.schedule", "Phase"),
    "Schedule": ("studies.schedule", "Schedule"),
    "load_schedule": ("studies.schedule", "load_schedule"),
    "example_schedule": ("studies.schedule", "example_schedule"),
    "schedule_to_toml": ("studies.schedule", "schedule_to_toml"),
    "wear_depth_m": ("model.wear", "wear_depth_m"),
    "write_run": ("io.export", "write_run"),
    "load_run": ("io.export", "load_run"),
    "plottable": ("io.export", "plottable"),
    "Run": ("io.export", "Run"),
    "plot_variables": ("report.run_plots", "plot_variables"),
    "params_in_range": ("model.validity", "params_in_range"),
    "params_in_range_by_field": ("model.validity", "params_in_range_by_field"),
    "PrecisionWarning": ("model.validity", "PrecisionWarning"),
    "VARIABLE_UNITS": ("sim.results", "VARIABLE_UNITS"),
    "relative_ranges": ("studies.sensitivity", "relative_ranges"),
    "load_ranges": ("studies.sensitivity", "load_ranges"),
    "SobolAccuracyWarning": ("studies.sensitivity", "SobolAccuracyWarning"),
    "run_sensitivity": ("report.sensitivity_outputs", "run_sensitivity"),
    "profile_pytree": ("model.pressure", "profile_pytree"),
    "RecompileWarning": ("model.params", "RecompileWarning"),
    "set_param": ("model.params", "set_param"),
    "get_param": ("model.params", "get_param"),
    "engagements_to_limit": ("model.wear", "engagements_to_limit"),
    "Actuator": ("model.control", "Actuator"),
    "ControlState": ("model.control", "ControlState"),
    "OpenLoop": ("model.control", "OpenLoop"),
    "SlipPI": ("model.control", "SlipPI"),
    "CONTROLLERS": ("model.control", "CONTROLLERS"),
    "slip_reference_rad_s": ("model.control", "slip_reference_rad_s"),
    "save_controller": ("io.controller_files", "save_controller"),
    "load_controller": ("io.controller_files", "load_controller"),
    "check_controller": ("model.control", "check_controller"),
    "Uncertainty": ("studies.uncertainty", "Uncertainty"),
    "Spread": ("studies.uncertainty", "Spread"),
    "default_uncertainty": ("studies.uncertainty", "default_uncertainty"),
    "load_uncertainty": ("studies.uncertainty", "load_uncertainty"),
    "uncertainty_from_dict": ("studies.uncertainty", "uncertainty_from_dict"),
    "sample_params": ("studies.uncertainty", "sample_params"),
    "sample_member": ("studies.uncertainty", "member"),
    "check_disjoint": ("studies.uncertainty", "check_disjoint"),
    "RobustSettings": ("studies.robust", "RobustSettings"),
    "robust_loss": ("studies.robust", "robust_loss"),
    "design_all": ("studies.robust", "design_all"),
    "monte_carlo": ("studies.robust", "monte_carlo"),
    "control_study": ("report.control_study", "study"),
    "monte_carlo_table": ("report.control_outputs", "monte_carlo_table"),
    "monte_carlo_markdown": ("report.control_outputs", "monte_carlo_markdown"),
    "plot_mc_distributions": ("report.control_outputs", "distributions_figure"),
    "plot_mc_histories": ("report.control_outputs", "histories_figure"),
}

__all__ = sorted(_EXPORTS)

# The flat modules of 0.1 (clutchjax.batch, clutchjax.params, ...) now live in the layers;
# the old import paths still work for one release and warn (DeprecationWarning).
_MOVED = {
    "batch": "io.batch",
    "calibration": "studies.calibration",
    "calibration_outputs": "report.calibration_outputs",
    "checkpoint": "io.checkpoint",
    "compile_cache": "io.compile_cache",
    "config": "model.config",
    "control": "model.control",
    "control_outputs": "report.control_outputs",
    "cycle": "studies.cycle",
    "cycle_outputs": "report.cycle_outputs",
    "cycle_plots": "report.cycle_plots",
    "driveline": "model.driveline",
    "engine": "model.engine",
    "export": "io.export",
    "fan": "model.fan",
    "files": "io.files",
    "friction": "model.friction",
    "limits": "sim.limits",
    "metrics": "model.metrics",
    "objectives": "sim.objectives",
    "optim": "studies.optim",
    "optimization_plots": "report.optimization_plots",
    "paper": "studies.paper",
    "params": "model.params",
    "plots": "report.plots",
    "posterior": "studies.posterior",
    "pressure": "model.pressure",
    "profile_optimization": "studies.profile_optimization",
    "reference": "sim.reference",
    "reproduce": "report.reproduce",
    "results": "sim.results",
    "robust": "studies.robust",
    "run_plots": "report.run_plots",
    "schedule": "studies.schedule",
    "sensitivity": "studies.sensitivity",
    "sensitivity_outputs": "report.sensitivity_outputs",
    "sensitivity_plots": "report.sensitivity_plots",
    "simulate": "sim.simulate",
    "state": "model.state",
    "store": "io.store",
    "targets": "studies.targets",
    "thermal": "model.thermal",
    "uncertainty": "studies.uncertainty",
    "validity": "model.validity",
    "wear": "model.wear",
}


class _MovedModule(importlib.abc.Loader):
    def __init__(self, new):
        self.new = new

    def create_module(self, spec):
        import warnings

        warnings.warn(f"{spec.name} moved to clutchjax.{self.new}; the old path goes in the next release", DeprecationWarning, stacklevel=3)
        return importlib.import_module(f"{__name__}.{self.new}")

    def exec_module(self, module):
        pass


class _MovedFinder(importlib.abc.MetaPathFinder):
    def find_spec(self, fullname, path=None, target=None):
        package, _, name = fullname.rpartition(".")
        if package == __name__ and name in _MOVED:
            return importlib.machinery.ModuleSpec(fullname, _MovedModule(_MOVED[name]))
        return None


if not any(isinstance(f, _MovedFinder) for f in sys.meta_path):
    sys.meta_path.append(_MovedFinder())


def __getattr__(name):
    if name == "__version__":
        from .io.version import package_version  # the one source of the version (0.0.0+unknown in a tree that is not installed)

        value = package_version()
    elif name in _EXPORTS:
        module, attr = _EXPORTS[name]
        value = importlib.import_module(f".{module}", __name__)
        if attr is not None:
            value = getattr(value, attr)
    elif name in _MOVED:
        value = importlib.import_module(f"{__name__}.{name}")  # through _MovedFinder: warns
    elif not name.startswith("_") and importlib.util.find_spec(f"{__name__}.{name}") is not None:
        value = importlib.import_module(f".{name}", __name__)  # a layer (clutchjax.model, ...), as eager imports made them attributes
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
    from .studies import paper as paper
    from .io.batch import BatchResult as BatchResult
    from .io.batch import run_batch as run_batch
    from .studies.calibration import TargetFit as TargetFit
    from .studies.calibration import calibrate as calibrate
    from .studies.calibration import compile_fit as compile_fit
    from .studies.calibration import fit_targets as fit_targets
    from .report.calibration_outputs import fit_figure as plot_fit  # noqa: F401
    from .report.calibration_outputs import write_fit as write_fit
    from .io.checkpoint import Checkpoint as Checkpoint
    from .io.checkpoint import run_identity as run_identity
    from .io.compile_cache import enable_compilation_cache as enable_compilation_cache
    from .model.config import SimConfig as SimConfig
    from .model.control import CONTROLLERS as CONTROLLERS
    from .model.control import Actuator as Actuator
    from .model.control import ControlState as ControlState
    from .model.control import OpenLoop as OpenLoop
    from .model.control import SlipPI as SlipPI
    from .model.control import check_controller as check_controller
    from .io.controller_files import load_controller as load_controller
    from .io.controller_files import save_controller as save_controller
    from .model.control import slip_reference_rad_s as slip_reference_rad_s
    from .report.control_outputs import distributions_figure as plot_mc_distributions  # noqa: F401
    from .report.control_outputs import histories_figure as plot_mc_histories  # noqa: F401
    from .report.control_outputs import monte_carlo_markdown as monte_carlo_markdown
    from .report.control_outputs import monte_carlo_table as monte_carlo_table
    from .studies.cycle import Cycle as Cycle
    from .studies.cycle import CycleConfig as CycleConfig
    from .studies.cycle import CycleEnergy as CycleEnergy
    from .studies.cycle import CycleHistory as CycleHistory
    from .studies.cycle import CycleResult as CycleResult
    from .studies.cycle import PhaseSummary as PhaseSummary
    from .studies.cycle import run_cycle as run_cycle
    from .report.cycle_outputs import write_cycle_outputs as write_cycle_outputs
    from .report.cycle_plots import engagements as plot_cycle_engagements  # noqa: F401
    from .report.cycle_plots import temperature_envelope as plot_cycle_temperature  # noqa: F401
    from .report.cycle_plots import wear_profile as plot_cycle_wear  # noqa: F401
    from .report.cycle_plots import write_cycle_figures as write_cycle_figures
    from .model.driveline import StepWarning as StepWarning
    from .model.driveline import check_step as check_step
    from .model.driveline import natural_periods_s as natural_periods_s
    from .io.export import Run as Run
    from .io.export import load_run as load_run
    from .io.export import plottable as plottable
    from .io.export import write_run as write_run
    from .model.fan import fan_load_Nm as fan_load_Nm
    from .io.files import atomic_save_figure as atomic_save_figure
    from .io.files import atomic_save_npz as atomic_save_npz
    from .io.files import atomic_write_text as atomic_write_text
    from .io.files import load_params as load_params
    from .io.files import load_profile as load_profile
    from .io.files import params_from_dict as params_from_dict
    from .io.files import params_to_dict as params_to_dict
    from .io.files import profile_from_dict as profile_from_dict
    from .io.files import profile_to_dict as profile_to_dict
    from .io.files import remove_stale_temporaries as remove_stale_temporaries
    from .io.files import save_params as save_params
    from .io.files import save_profile as save_profile
    from .model.friction import capacity_Nm as capacity_Nm
    from .model.friction import sliding_torque_Nm as sliding_torque_Nm
    from .model.friction import stribeck_mu as stribeck_mu
    from .sim.limits import check_budget as check_budget
    from .sim.limits import choose_step as choose_step
    from .sim.limits import with_step as with_step
    from .sim.objectives import MAIN_OBJECTIVES as MAIN_OBJECTIVES
    from .sim.objectives import Constraints as Constraints
    from .sim.objectives import Objectives as Objectives
    from .sim.objectives import chebyshev as chebyshev
    from .sim.objectives import objectives as objectives
    from .sim.objectives import penalty as penalty
    from .sim.objectives import weighted_sum as weighted_sum
    from .studies.optim import cosine_adam as cosine_adam
    from .studies.optim import dominance_loss as dominance_loss
    from .studies.optim import non_dominated as non_dominated
    from .studies.optim import percent_change as percent_change
    from .studies.optim import project as project
    from .studies.optim import projected_adam as projected_adam
    from .studies.optim import projected_step as projected_step
    from .studies.optim import simplex_weights as simplex_weights
    from .model.params import Clutch as Clutch
    from .model.params import Engine as Engine
    from .model.params import Fan as Fan
    from .model.params import ParameterError as ParameterError
    from .model.params import Params as Params
    from .model.params import RecompileWarning as RecompileWarning
    from .model.params import Shafts as Shafts
    from .model.params import Thermal as Thermal
    from .model.params import default_params as default_params
    from .model.params import get_param as get_param
    from .model.params import parameter_ranges as parameter_ranges
    from .model.params import parameter_table as parameter_table
    from .model.params import rpm_to_rad_s as rpm_to_rad_s
    from .model.params import set_param as set_param
    from .model.params import validate as validate
    from .studies.posterior import Posterior as Posterior
    from .studies.posterior import fit_quality_text as fit_quality_text
    from .studies.posterior import identifiability_text as identifiability_text
    from .studies.posterior import laplace as laplace
    from .studies.posterior import load_posterior as load_posterior
    from .studies.posterior import propagate as propagate
    from .studies.posterior import sample as sample_posterior  # noqa: F401
    from .studies.posterior import save_posterior as save_posterior
    from .studies.posterior import sweep_bands as sweep_bands
    from .model.pressure import FAMILIES as FAMILIES
    from .model.pressure import STRATEGIES as STRATEGIES
    from .model.pressure import Bernstein as Bernstein
    from .model.pressure import Exponential as Exponential
    from .model.pressure import FunctionProfile as FunctionProfile
    from .model.pressure import Linear as Linear
    from .model.pressure import Monotone as Monotone
    from .model.pressure import Quartic as Quartic
    from .model.pressure import Shifted as Shifted
    from .model.pressure import Sigmoid as Sigmoid
    from .model.pressure import Tabulated as Tabulated
    from .model.pressure import pressure_Pa as pressure_Pa
    from .model.pressure import profile_pytree as profile_pytree
    from .model.pressure import strategy as strategy
    from .sim.reference import simulate_hard_switch as simulate_hard_switch
    from .sim.results import VARIABLE_UNITS as VARIABLE_UNITS
    from .sim.results import History as History
    from .sim.results import Metrics as Metrics
    from .sim.results import Result as Result
    from .sim.results import ThermalHistory as ThermalHistory
    from .sim.results import ThermalMetrics as ThermalMetrics
    from .sim.results import ThermalResult as ThermalResult
    from .studies.robust import RobustSettings as RobustSettings
    from .studies.robust import design_all as design_all
    from .studies.robust import monte_carlo as monte_carlo
    from .studies.robust import robust_loss as robust_loss
    from .report.control_study import study as control_study  # noqa: F401
    from .report.run_plots import plot_variables as plot_variables
    from .studies.schedule import Phase as Phase
    from .studies.schedule import Schedule as Schedule
    from .studies.schedule import coast as coast
    from .studies.schedule import engage as engage
    from .studies.schedule import example_schedule as example_schedule
    from .studies.schedule import hold as hold
    from .studies.schedule import load_schedule as load_schedule
    from .studies.schedule import release as release
    from .studies.schedule import schedule_from_dict as schedule_from_dict
    from .studies.schedule import schedule_to_toml as schedule_to_toml
    from .studies.sensitivity import SobolAccuracyWarning as SobolAccuracyWarning
    from .studies.sensitivity import elasticities as elasticities
    from .studies.sensitivity import load_ranges as load_ranges
    from .studies.sensitivity import relative_ranges as relative_ranges
    from .studies.sensitivity import sobol_study as sobol_study
    from .report.sensitivity_outputs import run_sensitivity as run_sensitivity
    from .sim.simulate import Simulation as Simulation
    from .sim.simulate import rollout as rollout
    from .sim.simulate import simulate as simulate
    from .model.state import DrivelineState as DrivelineState
    from .model.state import State as State
    from .model.state import check_state as check_state
    from .model.state import initial_state as initial_state
    from .io.state_files import load_state as load_state
    from .io.state_files import save_state as save_state
    from .io.store import RecordError as RecordError
    from .io.store import identity as record_identity  # noqa: F401
    from .io.store import load_record as load_record
    from .io.store import save_record as save_record
    from .studies.targets import TARGET_METRICS as TARGET_METRICS
    from .studies.targets import Case as Case
    from .studies.targets import Free as Free
    from .studies.targets import Measured as Measured
    from .studies.targets import Targets as Targets
    from .studies.targets import free_parameters as free_parameters
    from .studies.targets import load_targets as load_targets
    from .studies.targets import targets_from_dict as targets_from_dict
    from .model.thermal import ThermalPlan as ThermalPlan
    from .model.thermal import thermal_plan as thermal_plan
    from .studies.uncertainty import Spread as Spread
    from .studies.uncertainty import Uncertainty as Uncertainty
    from .studies.uncertainty import check_disjoint as check_disjoint
    from .studies.uncertainty import default_uncertainty as default_uncertainty
    from .studies.uncertainty import load_uncertainty as load_uncertainty
    from .studies.uncertainty import member as sample_member  # noqa: F401
    from .studies.uncertainty import sample_params as sample_params
    from .studies.uncertainty import uncertainty_from_dict as uncertainty_from_dict
    from .model.validity import PrecisionWarning as PrecisionWarning
    from .model.validity import params_in_range as params_in_range
    from .model.validity import params_in_range_by_field as params_in_range_by_field
    from .model.wear import engagements_to_limit as engagements_to_limit
    from .model.wear import wear_depth_m as wear_depth_m
