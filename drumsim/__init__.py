"""drumsim: the cross-section of a rotating, oscillating or vibrating drum full of balls.

Conventions: SI units throughout, angles in radians (counter-clockwise positive), y up, the
chamber's centre at the origin of its body frame. Balls are spheres whose centres move in the
plane.

    import drumsim
    scene = drumsim.load_scene("rolling")
    result = drumsim.run(scene, backend="hertz", duration=2.0)
    result.save("run.npz")

``import drumsim`` is cheap: backends (numba, pymunk) are imported when first used.
"""
from __future__ import annotations

__version__ = "0.1.0"

from .errors import (BackendError, BudgetError, DrumsimError, HealthError, RecorderError, ResultFileError, RunError,
                     SceneError, TimeStepError)
from .health import HealthLimits
from .materials import PRESETS, Material, PairOverride, soften
from .motion import Motion, Oscillation, Revolution, Rotation, Vibration
from .result import ImpactHistogram, Impacts, PartContacts, PartRecord, PartTallies, Result, load_result
from .recorders import FrameRecorder, ImpactRecorder, PartRecorder, PartTally
from .scene import (Ball, Chamber, FlatWall, InitialState, Lifter, Obstacle, Part, RadiusDistribution, Scene,
                    Species, bed_fill_fraction)
from .scene_io import bundled_scenes, load_scene
from .run import run
from .plan import Plan, plan
from .initial import InitialBalls, initial_balls
from .backends import BACKENDS, available_backends, get_backend

__all__ = [
    "run", "plan", "Plan", "initial_balls", "InitialBalls", "load_scene", "bundled_scenes", "load_result",
    "Result", "Impacts", "ImpactHistogram", "PartTallies", "FrameRecorder", "ImpactRecorder", "PartTally",
    "PartRecorder", "PartRecord", "PartContacts",
    "Scene", "Chamber", "Species", "RadiusDistribution", "Lifter", "Obstacle", "Part", "FlatWall", "Ball",
    "InitialState", "Material", "PairOverride", "PRESETS", "Motion", "Rotation", "Oscillation", "Vibration",
    "Revolution", "bed_fill_fraction", "soften",
    "BACKENDS", "available_backends", "get_backend",
    "DrumsimError", "SceneError", "BackendError", "RecorderError", "TimeStepError", "RunError", "BudgetError",
    "ResultFileError", "HealthError", "HealthLimits",
    "export_gif", "export_side_by_side_gif", "render_frame", "compare", "sweep", "load_sweep", "accuracy_cost",
    "advise",
]

#: Public names served from modules that are imported on first use (they pull in Pillow,
#: imageio, matplotlib): name -> module.
_LAZY = {
    "export_gif": ".render",
    "export_side_by_side_gif": ".render",
    "render_frame": ".render",
    "compare": ".comparison",  # not "compare.py": importing it would shadow the function
    "sweep": ".sweeps",  # not "sweep.py", likewise
    "load_sweep": ".sweeps",
    "accuracy_cost": ".accuracy",
    "advise": ".accuracy",
}


def __getattr__(name: str):
    if name in _LAZY:
        import importlib

        value = getattr(importlib.import_module(_LAZY[name], __name__), name)
        globals()[name] = value  # later look-ups skip this hook
        return value
    raise AttributeError(f"module 'drumsim' has no attribute {name!r}")
