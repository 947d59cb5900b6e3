"""The table of backends. A backend is looked up by name and imported only when used.

Third-party backends register a ``Backend`` subclass under the entry-point group
``drumsim.backends``, e.g. in their pyproject.toml::

    [project.entry-points."drumsim.backends"]
    mybackend = "mypackage.backend:MyBackend"
"""
from __future__ import annotations

import importlib
from importlib.metadata import entry_points

from ..errors import BackendError
from ..scene import Scene
from .base import Backend

#: name -> "module:Class". Built-in backends.
BACKENDS: dict[str, str] = {
    "hertz": "drumsim.backends.hertz:HertzBackend",
    "pymunk": "drumsim.backends.pymunk:PymunkBackend",
}

ENTRY_POINT_GROUP = "drumsim.backends"


def _registered() -> dict[str, str]:
    table = dict(BACKENDS)
    for ep in entry_points(group=ENTRY_POINT_GROUP):
        table.setdefault(ep.name, ep.value)
    return table


def available_backends() -> list[str]:
    return sorted(_registered())


def get_backend(name: str | type[Backend]) -> type[Backend]:
    """The backend class registered as ``name`` (a Backend subclass is returned as it is: a
    backend can be run, and checked, before it is registered)."""
    if isinstance(name, type) and issubclass(name, Backend):
        return name
    table = _registered()
    if name not in table:
        raise BackendError(f"backend '{name}' is unknown (available: {', '.join(sorted(table))})")
    module, _, attr = table[name].partition(":")
    try:
        cls = getattr(importlib.import_module(module), attr)
    except (ImportError, AttributeError) as exc:
        raise BackendError(f"backend '{name}' ({table[name]}) cannot be loaded: {exc}") from exc
    if not (isinstance(cls, type) and issubclass(cls, Backend)):
        raise BackendError(f"backend '{name}' ({table[name]}) is not a drumsim Backend subclass")
    return cls


def check_scene(scene: Scene, cls: type[Backend]) -> None:
    """Refuse, before the first step, a scene calling for an effect the backend cannot simulate, or
    with rigid parts that it does not provide."""
    if scene.parts and "parts" not in cls.provides:
        raise BackendError(f"backend '{cls.name}' does not simulate rigid parts (scene '{scene.name}' has "
                           f"{len(scene.parts)}); use backend='hertz' or 'pymunk'")
    missing = [e for e in scene.effects if e not in cls.supported_effects]
    if not missing:
        return
    others = []
    for name in available_backends():
        if name == cls.name:
            continue
        try:
            other = get_backend(name)
        except Exception:  # an unimportable third-party backend does not block the message
            continue
        if all(e in other.supported_effects for e in scene.effects):
            others.append(name)
    hint = f"; use backend={others[0]!r}" if others else ""
    raise BackendError(
        f"backend '{cls.name}' cannot simulate {', '.join(repr(e) for e in missing)} "
        f"(supports: {', '.join(sorted(cls.supported_effects))}){hint}")
