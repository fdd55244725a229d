"""clutchjax: a differentiable JAX model of a high-speed dry friction clutch engagement.

The public API is what this module exports; everything else is internal.
"""

from importlib.metadata import PackageNotFoundError, version

from . import paper as paper
from .batch import BatchResult as BatchResult
from .batch import run_batch as run_batch
from .config import SimConfig as SimConfig
from .config import StepWarning as StepWarning
from .config import ThermalPlan as ThermalPlan
from .config import check_step as check_step
from .config import natural_periods_s as natural_periods_s
from .config import thermal_plan as thermal_plan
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
from .objectives import MAIN_OBJECTIVES as MAIN_OBJECTIVES
from .objectives import Constraints as Constraints
from .objectives import Objectives as Objectives
from .objectives import chebyshev as chebyshev
from .objectives import objectives as objectives
from .objectives import penalty as penalty
from .objectives import weighted_sum as weighted_sum
from .params import Clutch as Clutch
from .params import Engine as Engine
from .params import Fan as Fan
from .params import ParameterError as ParameterError
from .params import Params as Params
from .params import Shafts as Shafts
from .params import Thermal as Thermal
from .params import default_params as default_params
from .params import parameter_ranges as parameter_ranges
from .params import parameter_table as parameter_table
from .params import rpm_to_rad_s as rpm_to_rad_s
from .params import validate as validate
from .pressure import FAMILIES as FAMILIES
from .pressure import STRATEGIES as STRATEGIES
from .pressure import Bernstein as Bernstein
from .pressure import Exponential as Exponential
from .pressure import FunctionProfile as FunctionProfile
from .pressure import Linear as Linear
from .pressure import Monotone as Monotone
from .pressure import Quartic as Quartic
from .pressure import Sigmoid as Sigmoid
from .pressure import Tabulated as Tabulated
from .pressure import pressure_Pa as pressure_Pa
from .pressure import strategy as strategy
from .reference import simulate_hard_switch as simulate_hard_switch
from .sensitivity import elasticities as elasticities
from .sensitivity import sobol_study as sobol_study
from .simulate import History as History
from .simulate import Metrics as Metrics
from .simulate import Result as Result
from .simulate import ThermalHistory as ThermalHistory
from .simulate import ThermalMetrics as ThermalMetrics
from .simulate import ThermalResult as ThermalResult
from .simulate import rollout as rollout
from .simulate import simulate as simulate

try:
    __version__ = version("clutchjax")
except PackageNotFoundError:  # running from a source tree that is not installed
    __version__ = "0.0.0+unknown"
