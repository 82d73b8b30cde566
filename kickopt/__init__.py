"""kickopt: differentiable set-piece ball flight in JAX.

Simulate kicked footballs and futsal balls with drag and spin, bouncing off the ground, the
goal frame, the net and the wall, judge them per Law 10 on the whole flight, and
differentiate through it.
"""

from ._batch import simulate_batch as simulate_batch
from ._contacts import bounce as bounce
from ._entry import entry_margin as entry_margin
from ._evaluate import Noise as Noise
from ._evaluate import goal_fractions as goal_fractions
from ._evaluate import p_goal as p_goal
from ._evaluate import tolerances as tolerances
from ._find import Answer as Answer
from ._find import find_kick as find_kick
from ._flight import Flight as Flight
from ._flight import default_model as default_model
from ._flight import flight_from_solution as flight_from_solution
from ._flight import simulate as simulate
from ._flight import simulate_unjitted as simulate_unjitted
from ._flight import world_for as world_for
from ._frame import SHAPES as SHAPES
from ._frame import Frame as Frame
from ._frame import frame_for as frame_for
from ._integrate import RK4 as RK4
from ._integrate import AbstractIntegrator as AbstractIntegrator
from ._integrate import Events as Events
from ._integrate import Solution as Solution
from ._integrate import event_values as event_values
from ._kick import Kick as Kick
from ._kick import launch_direction as launch_direction
from ._kick import launch_state as launch_state
from ._model_file import load_model_file as load_model_file
from ._model_file import save_model_file as save_model_file
from ._models import AbstractDragLaw as AbstractDragLaw
from ._models import AbstractLiftLaw as AbstractLiftLaw
from ._models import AbstractModel as AbstractModel
from ._models import Aero as Aero
from ._models import ConstantDrag as ConstantDrag
from ._models import ConstantLift as ConstantLift
from ._models import GoffCarreDrag as GoffCarreDrag
from ._models import SaturatingLift as SaturatingLift
from ._models import SeedCorner as SeedCorner
from ._models import Vacuum as Vacuum
from ._outcome import Outcome as Outcome
from ._outcome import opening_margin as opening_margin
from ._presets import FOOTBALL as FOOTBALL
from ._presets import FUTSAL as FUTSAL
from ._presets import Ball as Ball
from ._presets import Goal as Goal
from ._presets import Preset as Preset
from ._presets import get_preset as get_preset
from ._presets import isa_air_density as isa_air_density
from ._scenario import Scenario as Scenario
from ._scenario import Wall as Wall
from ._scenario import corner as corner
from ._scenario import free_kick as free_kick
from ._scenario import futsal_penalty as futsal_penalty
from ._scenario import futsal_second_penalty as futsal_second_penalty
from ._scenario import penalty as penalty
from ._scenario import spot as spot
from ._sensitivity import Sensitivity as Sensitivity
from ._sensitivity import jacobian as jacobian
from ._sensitivity import sensitivity as sensitivity
from ._solve import Bounds as Bounds
from ._solve import SolveResult as SolveResult
from ._solve import SolveStatus as SolveStatus
from ._solve import default_bounds as default_bounds
from ._solve import solve as solve
from ._surfaces import SURFACES as SURFACES
from ._surfaces import Surface as Surface
from ._surfaces import get_surface as get_surface
from ._sweep import GridSampler as GridSampler
from ._sweep import NormalSampler as NormalSampler
from ._sweep import SweepResult as SweepResult
from ._sweep import choose_integrator as choose_integrator
from ._sweep import monte_carlo_summary as monte_carlo_summary
from ._sweep import sweep as sweep
from ._targets import Target as Target
from ._targets import resolve_target as resolve_target
from ._verify import Verification as Verification
from ._verify import verify as verify
from ._world import END_REASONS as END_REASONS
from ._world import SURFACE_NAMES as SURFACE_NAMES
from ._world import World as World

# Loaded on first use: diffrax takes most of a second to import, optax (the fit's) a fifth.
_LAZY = {"Diffrax": ("._diffrax", "Diffrax"), "fit_tracks": ("._fit", "fit"),
         "FitResult": ("._fit", "FitResult"), "Track": ("._fit", "Track"),
         "read_tracks": ("._fit", "read_tracks")}


def __getattr__(name):
    if name in _LAZY:
        import importlib

        module, attribute = _LAZY[name]
        return getattr(importlib.import_module(module, __name__), attribute)
    raise AttributeError(f"module 'kickopt' has no attribute {name!r}")


def _version() -> str:
    from importlib.metadata import PackageNotFoundError, version

    try:
        return version("kickopt")
    except PackageNotFoundError:  # a source tree that was never installed
        return "0+unknown"


__version__ = _version()
