"""The errors drumsim raises, so that callers can catch ours apart from Python's."""


class DrumsimError(Exception):
    """Base of every error drumsim raises on purpose."""


class SceneError(DrumsimError, ValueError):
    """A scene (or scene file) is malformed or physically impossible.

    The message names the field, the value and the allowed range, e.g.
    ``species[0] 'media': radius -0.002 m must be > 0``.
    """


class BackendError(DrumsimError, ValueError):
    """A backend cannot run this scene as asked (unknown backend, unsupported effect, bad option)."""


class RecorderError(DrumsimError, ValueError):
    """A recorder was asked for something it cannot keep (an unknown field, a bad interval)."""


class RunError(DrumsimError, ValueError):
    """A run was asked for something it cannot do: a bad seed, an output path it cannot write, a
    checkpoint that does not belong to it, values that conflict with the checkpoint it resumes."""


class BudgetError(RunError):
    """A run's plan asks for more steps, balls or memory than its budget (:data:`drumsim.plan.BUDGET`);
    the message gives the estimate. ``allow_long=True`` (``--allow-long``) runs it anyway."""


class ResultFileError(DrumsimError, ValueError):
    """A result or checkpoint file is missing, truncated, corrupted or not drumsim's, or cannot be
    written."""


class HealthError(BackendError):
    """A run went unhealthy (:mod:`drumsim.health`): a value became non-finite, a ball left the
    chamber, an overlap or the energy budget went past its limit. ``breach`` holds the figures;
    ``partial_result`` (set by the run loop) every frame so far."""

    def __init__(self, message: str, breach=None) -> None:
        super().__init__(message)
        self.breach = breach


class TimeStepError(DrumsimError, ValueError):
    """A user time step is not a positive number, or is above the stable limit of the backend
    for this scene."""


class MissingExtraError(DrumsimError, ImportError):
    """A feature needs an optional dependency that is not installed; the message names the
    ``pip install "drumsim[EXTRA]"`` that brings it."""


def import_extra(module: str, extra: str, what: str):
    """``import module`` for the feature ``what``, or a :class:`MissingExtraError` naming the
    extra of drumsim that installs it (pandas, Dask and the VTK writer stay out of the base
    install, so that ``pip install drumsim`` is quick)."""
    import importlib

    try:
        return importlib.import_module(module)
    except ImportError as exc:
        raise MissingExtraError(f"{what} needs {module.split('.')[0]}, which is not installed "
                                f"({exc}); install it with: pip install \"drumsim[{extra}]\"") from None


def check_field_types(obj, where: str, skip: tuple[str, ...] = ()) -> None:
    """Refuse a dataclass field whose value is not of its annotated kind (float, int, str, or None
    where the annotation allows it), naming the field and the value.

    Scene files are typed by hand: ``radius = "0.1"`` or ``count = true`` should be a clear
    SceneError, not a TypeError from a comparison deep inside a check. Numbers must be finite.
    Booleans are not numbers here (TOML ``true`` is a typo for a number). Fields named in
    ``skip`` are left to the caller, which checks them itself.
    """
    import dataclasses
    import math
    import numbers

    for f in dataclasses.fields(obj):
        if f.name in skip:
            continue
        annotation = f.type if isinstance(f.type, str) else getattr(f.type, "__name__", str(f.type))
        kinds = {k.strip() for k in annotation.split("|")}
        value = getattr(obj, f.name)
        at = f"{where}: {f.name}" if where else f.name
        if value is None and "None" in kinds:
            continue
        if kinds & {"float", "int"}:
            if isinstance(value, bool) or not isinstance(value, numbers.Real):
                raise SceneError(f"{at} {value!r} must be a number")
            if not math.isfinite(value):
                raise SceneError(f"{at} {value} must be finite")
        elif "str" in kinds and not isinstance(value, str):
            raise SceneError(f"{at} {value!r} must be a string")
