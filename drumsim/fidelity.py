"""Fidelity settings: a backend, its knobs and a softening of the scene, and the named presets.

A :class:`Setting` is what one row of the accuracy study (:mod:`drumsim.accuracy`) runs, and a
preset of :data:`FIDELITY` is a setting per backend named by what it guarantees, as measured by
that study on the bundled drums. ``drumsim.run(scene, backend, options={"fidelity": "preview"})``,
``drumsim.plan(...)`` with the same options and ``drumsim run --fidelity preview`` resolve a preset
through :func:`resolve` before the backend is built; a knob the preset sets may not be given again
(the guarantee would no longer hold), other knobs may. A backend the preset has no setting for is
refused with the backends that have one.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

from .errors import BackendError


@dataclass(frozen=True)
class Setting:
    """One way to run a scene: ``backend`` with ``options``, on the scene with every finite Young's
    modulus divided by ``soften`` (:func:`drumsim.materials.soften`; 1: the real modulus)."""

    label: str
    backend: str
    options: dict[str, Any] = field(default_factory=dict)
    soften: float = 1.0
    family: str = ""  # which knob this setting varies, for grouping in the study's plots

    def scene(self, scene):
        """The scene this setting runs (softened if it says so)."""
        if self.soften == 1.0:
            return scene
        from .materials import soften

        return soften(scene, self.soften)

    def describe(self) -> str:
        opts = ", ".join(f"{k}={v}" for k, v in self.options.items())
        return (f"`{self.backend}`" + (f" with {opts}" if opts else "")
                + (f", Young's modulus / {self.soften:g}" if self.soften != 1.0 else ""))

    def to_dict(self) -> dict[str, Any]:
        return {"label": self.label, "backend": self.backend, "options": dict(self.options), "soften": self.soften,
                "family": self.family}

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> "Setting":
        return cls(d["label"], d["backend"], dict(d.get("options") or {}), float(d.get("soften", 1.0)),
                   d.get("family", ""))


#: The reference: hertz, the real modulus, 0.02 t_c at the expected impact speed (and 0.2 T_R).
REFERENCE = Setting("reference: hertz 0.02 t_c", "hertz", {"dt_fraction": 0.02, "rayleigh_fraction": 0.2},
                    family="reference")

#: hertz's stable limit (backends/hertz.py): dt <= min(0.2 t_c, 0.5 T_R).
_STABLE = {"dt_fraction": 0.2, "rayleigh_fraction": 0.5}


def hertz_step(fraction: float, label: str | None = None, soften: float = 1.0) -> Setting:
    """hertz at ``fraction`` of its stable limit min(0.2 t_c, 0.5 T_R) (each bound scaled alike)."""
    opts = {k: v * fraction for k, v in _STABLE.items()}
    what = f"{fraction:g} stable" if soften == 1 else f"E / {soften:g}, {fraction:g} stable"
    return Setting(label or f"hertz {what}", "hertz", opts, soften, "softened" if soften != 1 else "step")


def pymunk_setting(step: float, iterations: int, sagitta: float | None = None, family: str = "step x iterations"
                   ) -> Setting:
    opts: dict[str, Any] = {"step_fraction": step, "iterations": iterations}
    label = f"pymunk step {step:g}, {iterations} it"
    if sagitta is not None:
        opts["sagitta_fraction"] = sagitta
        label += f", sagitta {sagitta:g}"
    return Setting(label, "pymunk", opts, family=family)


@dataclass(frozen=True)
class Fidelity:
    """A named preset: per backend the setting that meets ``guarantee`` on the bundled drums."""

    name: str
    guarantee: str  # what it guarantees, on which scenes
    tolerances: dict[str, float]  # the guarantee as the accuracy study's tolerances (quantity -> tolerance)
    settings: dict[str, Setting]  # backend name -> setting
    cost: str = ""  # what it costs there, against the reference
    evidence: str = ""  # the study that measured it


#: The presets, chosen from the accuracy study of the bundled drums (comparisons/accuracy_cost/):
#: what each is *shown* to meet there (the study's verdict "good enough" on 2 seeds x a 2 s steady
#: window, against the reference), not what it may also meet undecided at that run length.
FIDELITY: dict[str, Fidelity] = {}
_STUDY = "comparisons/accuracy_cost/report.md (rolling and cataracting, 2 seeds x 2 s windows)"


def _register(*presets: Fidelity) -> None:
    for p in presets:
        FIDELITY[p.name] = p


_register(
    Fidelity("preview",
             "the flow regime, seed by seed, and the median ball-ball impact speed within 10 % on the rolling and "
             "cataracting drums; angle of repose and power not shown within 1 deg / 5 % at the study's length "
             "(on rolling pymunk's errors 0.7 +- 0.8 deg, 3 % +- 4 %: within the noise)",
             {"regime": 0.0, "impact_speed_p50_ball_ball": 0.10},
             {"pymunk": pymunk_setting(0.25, 5), "hertz": hertz_step(1.0)},
             "pymunk 22-31x cheaper than the reference (0.93-1.06 CPU-s per simulated second; at step 0.5, 2x "
             "cheaper again and as good in the study, the run's health monitor refuses some seeds of cataracting: "
             "overlaps above 25 %); hertz has nothing cheaper shown on both drums than its stable limit, 7.3-7.5x "
             "(E / 10 cannot run cataracting: overlaps above 25 % of a radius)", _STUDY),
    Fidelity("engineering",
             "the regime and the ball-ball impact-speed median and p90 within 10 % on the rolling and cataracting "
             "drums; with hertz also, on cataracting, power within 5 % and impact rates within 10 %, on rolling the "
             "bed's centre-of-mass radius within 2 % (ball-wall spectra of the rolling drum: too few impacts in a "
             "short study to decide)",
             {"regime": 0.0, "impact_speed_p50_ball_ball": 0.10, "impact_speed_p90_ball_ball": 0.10},
             {"hertz": hertz_step(1.0), "pymunk": pymunk_setting(0.1, 10)},
             "hertz at its stable limit (0.2 t_c, 0.5 T_R) 7.3-7.5x cheaper than the reference (4.1 CPU-s per "
             "simulated second on rolling); pymunk step 0.1 x 10 iterations 9.4-11x", _STUDY),
    Fidelity("reference",
             "the converged reference of the accuracy study: hertz's default step (0.02 t_c at the expected impact "
             "speed), which keeps an isolated impact's restitution within 1 % (comparisons/hertz_step_restitution.py)",
             {}, {"hertz": REFERENCE},
             "21-30 CPU-s per simulated second on the cataracting and rolling drums (272 and 318 balls)", _STUDY),
)


def preset(name: str) -> Fidelity:
    """The preset called ``name``; a clear error lists the others."""
    if name not in FIDELITY:
        raise BackendError(f"fidelity {name!r} is not a preset (presets: {', '.join(FIDELITY) or 'none'})")
    return FIDELITY[name]


def resolve(scene, backend: str, options: dict[str, Any] | None) -> tuple[Any, dict[str, Any] | None, str | None]:
    """(scene, options, preset name) with ``options['fidelity']`` replaced by the preset's knobs for
    ``backend`` and the scene softened as it says; without a fidelity option, as given."""
    if not options or "fidelity" not in options:
        return scene, options, None
    options = dict(options)
    name = options.pop("fidelity")
    p = preset(name)
    if backend not in p.settings:
        raise BackendError(f"fidelity {name!r} has no setting for backend '{backend}' (it has: "
                           f"{', '.join(p.settings)}): {p.guarantee}")
    s = p.settings[backend]
    clash = sorted(k for k in options if k in s.options and options[k] != s.options[k])
    if clash:
        raise BackendError(f"fidelity {name!r} sets {', '.join(f'{k} = {s.options[k]!r}' for k in clash)} "
                           f"(given: {', '.join(f'{k} = {options[k]!r}' for k in clash)}); its guarantee holds "
                           "only with its own values: drop those options or the preset")
    return s.scene(scene), {**s.options, **options}, name


def effective_key(setting: Setting, sim) -> tuple:
    """What makes two settings the same run: the backend, the softening, the step actually taken
    (to 4 significant digits) and the knobs that change the physics, read from a built backend
    ``sim`` (so that two option sets capped to one step are one setting)."""
    dt = float(f"{sim.dt:.4g}")
    if setting.backend == "pymunk":
        meta = sim.meta()
        opts = {k: v for k, v in sim.option_values.items() if k not in ("step_fraction", "sagitta_fraction")}
        return ("pymunk", setting.soften, dt, meta["wall_segments"], tuple(sorted(opts.items())))
    if setting.backend == "hertz":
        return ("hertz", setting.soften, dt)
    return (setting.backend, setting.soften, dt, tuple(sorted(sim.option_values.items())))
