"""The paper's solver: an explicit Hertz DEM of balls in a moving chamber (backend ``"hertz"``).

Model (each piece documented and cited where its formula lives):

* normal: Hertz, eqs. (7)-(12) with the erratum (eta is a sum), Tsuji damping whose coefficient is
  solved from the restitution so that an isolated impact rebounds with exactly e
  (:mod:`drumsim.effects.contact`); the force is clipped at zero;
* tangential: Mindlin spring with Coulomb limit and per-contact history (:mod:`drumsim.effects.friction`);
* rolling: constant directional torque (:mod:`drumsim.effects.rolling`), only if the scene asks;
* drag, buoyancy, added mass, rotational drag, a lubricated restitution (:mod:`drumsim.effects.drag`),
  electrostatic (:mod:`drumsim.effects.electrostatic`) and magnetic forces
  (:mod:`drumsim.effects.magnetic`), only if the scene asks, through the compiled terms of
  :mod:`drumsim.backends.field_kernels`;
* walls: flat segments, the concave drum wall, convex obstacles and vertices, in the chamber's body
  frame, with the wall's own velocity in the relative velocity (:mod:`drumsim.geometry`);
* time stepping: velocity Verlet (second order, symplectic), velocity-dependent forces evaluated with
  the half-step velocity as in LAMMPS;
* contact search: a Verlet list with a skin, built from bins by a counting sort (O(N) per
  rebuild and per step), rebuilt when a ball has moved half the skin in the lab or the chamber
  frame; the all-pairs search stays as the reference (option ``neighbor_search = "brute"``);
* memory order: the kernels renumber the balls in cell order every ``sort_every`` rebuilds, so
  that neighbours in space are neighbours in memory; every output is mapped back to the scene's
  ball order (frames, impact and contact rows, the checkpoint keeps the numbering);
* threads: the force loop and the integration run on ``threads`` numba threads, with results
  bit-identical to one thread (:mod:`drumsim.backends.hertz_kernels` says how).

Time step: ``dt = min(dt_fraction t_c, rayleigh_fraction T_R, 0.1 tau_d)`` (defaults 0.02 and 0.2; tau_d the drag's
relaxation time, with drag) with t_c the Hertz contact time at
the highest expected impact speed (fall across the chamber + wall speed omega R + vibration speed
A omega + the balls' initial speeds; ball-ball closing speed twice that) and T_R the Rayleigh time
of the smallest ball. A user ``dt`` above ``min(0.2 t_c, 0.5 T_R, 0.5 tau_d)`` is refused: with fewer than five
steps per contact, explicit integration of the stiffening Hertz spring gains energy and balls pass
through each other.
"""
from __future__ import annotations

import contextlib
import math
import os
from typing import Any, ClassVar

import numpy as np

from ..effects.contact import (damping_for_restitution, effective_mass, effective_radius,
                               hertz_contact_time, rayleigh_time)
from ..effects.drag import chamber_acceleration
from ..errors import BackendError, SceneError, TimeStepError
from ..initial import InitialBalls, scene_geometry
from ..result import ContactForces, Impacts
from ..scene import Scene
from .base import (Backend, BackendOption, Frame, PartFrame, drag_relaxation_time, expected_impact_speed, in_range,
                   whole_number)

#: threads='auto' (the default): one thread for every AUTO_BALLS_PER_THREAD balls, at most
#: AUTO_THREADS_MAX, never more than numba may start nor than the cores that the 1-minute load average
#: leaves idle, plus this one. Measured on 2 idle cores (comparisons/bench_scaling.py, medians of
#: runs): 2 threads give 1.2-1.8x one at N = 2000, 1.65-1.9x at 8000; on a busy core the per-step
#: barriers wait for the descheduled thread (0.3-0.8x measured), so a loaded machine gets one
AUTO_BALLS_PER_THREAD = 1000
AUTO_THREADS_MAX = 2
#: sort_every='auto': renumber at every AUTO_SORT_EVERY-th rebuild from AUTO_SORT_BALLS balls on.
#: The memory order cost 1.2x at N = 8000, 2.3x at 20 000 and ~1.06x at 2000; at 500 sorting is ~3 %
#: slower (the arrays stay in cache). Threads need it too: a chunk is a range of ball numbers, and two
#: threads at N = 2000 gave 1.07x one thread unsorted (most pairs joined two chunks), 1.6x sorted.
#: Not tied to the thread count, so that any count gives the same results, bit for bit
AUTO_SORT_EVERY = 20
AUTO_SORT_BALLS = 1000
assert AUTO_SORT_BALLS <= 2 * AUTO_BALLS_PER_THREAD  # every run that 'auto' threads is sorted

#: The stable limit, as fractions of the contact time and the Rayleigh time (and of the drag's
#: relaxation time: explicit drag on the predicted velocity is stable below 2 tau_d).
STABLE_CONTACT_FRACTION = 0.2
STABLE_RAYLEIGH_FRACTION = 0.5
STABLE_DRAG_FRACTION = 0.5
#: the automatic step's fraction of the drag's relaxation time (velocity error ~ dt / (2 tau_d))
DRAG_STEP_FRACTION = 0.1

_GAMMA_CACHE: dict[float, float] = {}


def _gamma(e: float) -> float:
    """Tsuji damping for restitution e, solved once per value (compiled integrator)."""
    if e not in _GAMMA_CACHE:
        from .compiled import restitution_for_damping

        _GAMMA_CACHE[e] = damping_for_restitution(e, restitution_for_damping)
    return _GAMMA_CACHE[e]


_LUBRICATION_TABLE: list = []


def lubrication_table() -> tuple[np.ndarray, np.ndarray]:
    """(e, gamma): the restitution of the clipped Hertz-Tsuji impact on a grid of gamma in
    [0, 12] (step 0.02; e = 1 to below the least wet restitution, 0.01 at gamma 10.7), e
    ascending, for a contact's damping from its lubricated restitution by interpolation (the
    restitution it gives within 1.4e-4 of the one asked, e in [0.01, 1]). Computed once per
    process (~0.5 s)."""
    if not _LUBRICATION_TABLE:
        from .compiled import restitution_for_damping as compiled

        gamma = np.linspace(12.0, 0.0, 601)
        e = np.array([compiled(g) for g in gamma])
        _LUBRICATION_TABLE.append((e, gamma))
    return _LUBRICATION_TABLE[0]


def time_step_limits(scene: Scene, balls: InitialBalls, impact_speed: float | None = None) -> dict[str, float]:
    """Hertz contact time t_c at the highest expected impact speed, Rayleigh time T_R and the
    speed used, for the softest-to-resolve contacts of this scene (smallest ball of each species)."""
    v_ball = impact_speed if impact_speed is not None else expected_impact_speed(scene, balls)
    geom = scene_geometry(scene)
    t_c, t_r = math.inf, math.inf
    smallest: dict[int, int] = {}
    for k in range(balls.n):
        s = int(balls.species[k])
        if s not in smallest or balls.radii[k] < balls.radii[smallest[s]]:
            smallest[s] = k
    reps = list(smallest.values())
    surface_materials = {int(x) for x in geom.material}
    parts = None
    if scene.parts:
        from ..parts import scene_parts_arrays

        parts = scene_parts_arrays(scene)
        surface_materials |= {int(x) for x in parts.material}
    for a in reps:
        ma = scene.materials[balls.material[a]]
        if ma.is_rigid:
            raise SceneError(f"species '{scene.species[int(balls.species[a])].name}': material '{ma.name}' is "
                             "rigid; backend 'hertz' needs balls with a finite youngs_modulus (only surfaces "
                             "may be rigid: two rigid balls have no contact stiffness)")
        t_r = min(t_r, rayleigh_time(balls.radii[a], ma.density, ma.shear_modulus, ma.poisson_ratio))
        for b in reps:
            pair = scene.pair(ma.name, scene.materials[balls.material[b]].name)
            t_c = min(t_c, hertz_contact_time(
                effective_mass(balls.masses[a], balls.masses[b]),
                effective_radius(balls.radii[a], 1.0 / balls.radii[b]),
                pair.effective_modulus, 2.0 * v_ball))
        for sm in surface_materials:
            pair = scene.pair(ma.name, scene.materials[sm].name)
            t_c = min(t_c, hertz_contact_time(balls.masses[a], balls.radii[a], pair.effective_modulus, v_ball))
    if parts is not None:  # a free part's corners on the walls and on other parts
        for p in np.flatnonzero(parts.free):
            mp = scene.materials[parts.material[p]].name
            for sm in surface_materials:
                pair = scene.pair(mp, scene.materials[sm].name)
                t_c = min(t_c, hertz_contact_time(parts.mass[p], parts.stiffness_radius[p], pair.effective_modulus,
                                                  v_ball))
    t_d = drag_relaxation_time(scene, balls, v_ball)
    return {"contact_time": t_c, "rayleigh_time": t_r, "impact_speed": v_ball, "drag_time": t_d,
            "dt_limit": min(STABLE_CONTACT_FRACTION * t_c, STABLE_RAYLEIGH_FRACTION * t_r, STABLE_DRAG_FRACTION * t_d)}


def auto_time_step(limits: dict[str, float], options: dict[str, Any]) -> float:
    """The automatic step [s]: min(dt_fraction t_c, rayleigh_fraction T_R, 0.1 tau_d) of :func:`time_step_limits`."""
    return min(options["dt_fraction"] * limits["contact_time"], options["rayleigh_fraction"] * limits["rayleigh_time"],
               DRAG_STEP_FRACTION * limits["drag_time"])


@contextlib.contextmanager
def _numba_threads(count: int):
    """numba's thread count for this thread set to ``count`` for the block (0: left as it is)."""
    if not count:
        yield
        return
    import numba

    before = numba.get_num_threads()
    numba.set_num_threads(count)
    try:
        yield
    finally:
        numba.set_num_threads(before)


def _idle_cores() -> int:
    """Cores this process may use that the 1-minute load average leaves idle (all of them where
    the system keeps no load average)."""
    try:
        cores = len(os.sched_getaffinity(0))
    except AttributeError:
        cores = os.cpu_count() or 1
    try:
        load = os.getloadavg()[0]
    except (AttributeError, OSError):
        return cores
    return max(0, cores - round(load))


class HertzBackend(Backend):
    """Explicit Hertz-Mindlin DEM (the reference backend)."""

    name: ClassVar[str] = "hertz"
    supported_effects: ClassVar[frozenset[str]] = frozenset({"gravity", "contact", "friction", "rolling", "drag",
                                                             "electrostatic", "magnetic"})
    provides: ClassVar[frozenset[str]] = frozenset({"elastic_energy", "chamber_work", "chamber_torque", "impacts",
                                                    "checkpoint", "effect_work", "parts"})
    options: ClassVar[dict[str, BackendOption]] = {
        "dt_fraction": BackendOption(
            0.02, "time step as a fraction of the Hertz contact time at the highest expected impact speed "
            "(0.02 keeps an isolated impact's restitution within 1 % of e at any phase; 0.05 is 2.5x faster, within 2 %)",
            in_range(0.0, STABLE_CONTACT_FRACTION), f"(0, {STABLE_CONTACT_FRACTION}]"),
        "rayleigh_fraction": BackendOption(
            0.2, "time step bound as a fraction of the Rayleigh time of the smallest ball",
            in_range(0.0, STABLE_RAYLEIGH_FRACTION), f"(0, {STABLE_RAYLEIGH_FRACTION}]"),
        "impact_speed": BackendOption(
            None, "highest expected impact speed [m/s] for the time step (None: estimated from the scene)",
            lambda v: v is None or (isinstance(v, (int, float)) and not isinstance(v, bool) and 0 < v <= 1e4),
            "None or in (0, 1e4] m/s"),
        "skin": BackendOption(
            0.5, "neighbour-list skin as a fraction of the smallest radius (larger: fewer rebuilds, more pairs)",
            in_range(0.0, 4.0), "(0, 4]"),
        "neighbor_search": BackendOption(
            "cells", "'cells' (sorted bins, O(N)) or 'brute' (all pairs, O(N^2), the reference)",
            lambda v: v in ("cells", "brute"), "'cells' or 'brute'"),
        "max_overlap": BackendOption(
            0.25, "largest overlap / radius tolerated before the run stops as unresolved (soft liners "
            "under steel parts reach ~10 % physically; a quarter of a radius means impacts outran the step)",
            in_range(0.0, 1.0), "(0, 1]"),
        "record_contact_forces": BackendOption(
            False, "record each contact as it ends: peak normal force, normal and tangential impulse, duration "
            "(Result.contact_forces); off costs nothing (compiled out)",
            lambda v: isinstance(v, bool), "True or False"),
        "chunk": BackendOption(
            2000, "steps per call into the compiled kernel (speed only: results do not depend on it)",
            whole_number(1, 10**9), "whole number >= 1"),
        "threads": BackendOption(
            "auto", "threads for the force loop and the integration (results are bit-identical for any count; on a "
            "busy core the per-step barriers cost more than the second core gives); "
            f"'auto': up to {AUTO_THREADS_MAX} of the processors numba may use, one per {AUTO_BALLS_PER_THREAD} balls "
            "(small scenes run faster on one), one where the load average leaves no core idle; a scene with rigid "
            "parts, drag, electrostatic or magnetic forces runs on one",
            lambda v: v == "auto" or (isinstance(v, int) and not isinstance(v, bool) and 1 <= v <= 1024),
            "'auto' or a whole number in [1, 1024]"),
        "sort_every": BackendOption(
            "auto", "renumber the balls in cell order (neighbours in space close in memory) at every n-th "
            f"neighbour-list rebuild; 0: never; 'auto': {AUTO_SORT_EVERY} from {AUTO_SORT_BALLS} balls on, else never "
            "(changes results at round-off only: the order of sums); never in a "
            "scene with rigid parts, drag, electrostatic or magnetic forces",
            lambda v: v == "auto" or (isinstance(v, int) and not isinstance(v, bool) and 0 <= v <= 10**9),
            "'auto' or a whole number >= 0"),
        "debug_unchecked_dt": BackendOption(
            False, "debug only: accept a dt above the stable limit (to see the health monitor catch it)",
            lambda v: isinstance(v, bool), "True or False"),
    }

    def __init__(self, scene: Scene, balls: InitialBalls, *, dt: float | None = None,
                 options: dict[str, Any] | None = None) -> None:
        super().__init__(scene, balls, dt=dt, options=options)
        from . import field_kernels
        from . import hertz_kernels as kern

        from . import part_kernels

        self._k, self._pk = kern, part_kernels
        opt = self.option_values
        self.limits = time_step_limits(scene, balls, opt["impact_speed"])
        if dt is not None and dt > self.limits["dt_limit"] and not opt["debug_unchecked_dt"]:
            raise TimeStepError(
                f"dt {dt:.4g} s is above the stable limit {self.limits['dt_limit']:.4g} s of backend 'hertz' "
                f"for this scene (allowed: 0 < dt <= min({STABLE_CONTACT_FRACTION} t_c, "
                f"{STABLE_RAYLEIGH_FRACTION} T_R, {STABLE_DRAG_FRACTION} tau_d), Hertz contact time t_c = "
                f"{self.limits['contact_time']:.4g} s at {self.limits['impact_speed']:.3g} m/s, Rayleigh time T_R = "
                f"{self.limits['rayleigh_time']:.4g} s, drag relaxation time tau_d = {self.limits['drag_time']:.4g} s)")
        self._dt = float(dt) if dt is not None else auto_time_step(self.limits, opt)
        effects = set(scene.effects)
        self._contact_on = "contact" in effects
        self._friction_on = "friction" in effects
        self._rolling_on = "rolling" in effects
        self._recording = bool(opt["record_contact_forces"])
        g = np.asarray(scene.gravity, dtype=float) if "gravity" in effects else np.zeros(2)
        self._g = (float(g[0]), float(g[1]))

        # ball state
        n = balls.n
        self.x = balls.positions.astype(float).copy()
        self.v = balls.velocities.astype(float).copy()
        self.th = np.zeros(n)
        self.w = balls.spins.astype(float).copy()
        self.acc = np.zeros((n, 2))
        self.alpha = np.zeros(n)
        self.r = balls.radii.astype(float)
        # with added mass, the inertial mass m + m_a (drumsim.effects.drag): contacts and
        # accelerations see it, the drag term keeps the weight at m g
        self.m = balls.masses.astype(float) + field_kernels.added_masses(scene, self.r)
        self.inertia = balls.inertias.astype(float)
        self.mat = balls.material.astype(np.int64)
        # the kernels' numbering: kernel ball k is scene ball order[k] (renumbered in cell order)
        self.order = np.arange(n, dtype=np.int64)
        self._scene_balls = (self.r.copy(), self.m.copy(), self.inertia.copy(), self.mat.copy())

        # pair tables over materials
        mats = scene.materials
        nm = len(mats)
        self.estar, self.gstar, self.gamma, self.mu, self.mur = (np.zeros((nm, nm)) for _ in range(5))
        for a in range(nm):
            for b in range(nm):
                p = scene.pair(mats[a].name, mats[b].name)
                self.estar[a, b], self.gstar[a, b] = p.effective_modulus, p.effective_shear_modulus
                self.gamma[a, b], self.mu[a, b], self.mur[a, b] = _gamma(p.restitution), p.friction, p.rolling_friction

        # surfaces
        geom = scene_geometry(scene)
        self.geometry = geom
        self.seg, self.conc, self.conv = geom.segments, geom.concave, geom.convex
        self.surf_mat, self.surf_class = geom.material, geom.surface_class

        # the effects beyond contact; their per-ball arrays: charges self.q, susceptibilities
        self._drag, self._elec, self._magn = field_kernels.build_terms(scene, balls, self._g, geom)
        self._fields_on = any(t is not None for t in (self._drag, self._elec, self._magn))
        self.q = self._elec.q if self._elec is not None else np.zeros(n)
        self.chi = self._magn.chi if self._magn is not None else np.zeros(n)

        # neighbour lists and histories (H values a contact: the spring, the recording's, and a
        # lubricated contact's own damping)
        self._h = kern.HISTORY_RECORDING if self._recording else 1
        self._lub = None
        if "drag" in effects and scene.drag.lubrication:
            e_table, g_table = lubrication_table()
            e_dry = np.array([[scene.pair(a.name, b.name).restitution for b in mats] for a in mats]).reshape(nm, nm)
            self._lub = kern.Lubrication(float(scene.fluid.viscosity), e_dry, e_table, g_table, self._h)
            self._h += 1
        self._init_parts(scene, geom)
        # (with no balls, only the parts' candidate lists use it: a tenth of a part's size)
        self.skin = opt["skin"] * float(self.r.min()) if n else 0.1 * scene.chamber.radius * bool(scene.parts)
        cap = 8 * n + 64
        self.nb_start = np.zeros(n + 1, np.int64)
        self.nb_j = np.zeros(cap, np.int64)
        self.nb_h = np.zeros((cap, self._h))
        self.nb_on = np.zeros(cap, np.uint8)
        self.nb_k = np.zeros((cap, self._pair_columns()))  # the pairs' constants: the kernels fill it
        kw = max(1, min(geom.n_surfaces, 4))
        self.wc_n = np.zeros(n, np.int64)
        self.wc_s = np.zeros((n, kw), np.int64)
        self.wc_h = np.zeros((n * kw, self._h))  # row i kw + q
        self.wc_on = np.zeros((n, kw), np.uint8)
        # references far away force a build on the first step
        self.x_ref = np.full((n, 2), 1e30)
        self.xb = np.zeros((n, 2))
        self.xb_ref = np.full((n, 2), 1e30)
        self._scratch = kern.Scratch(np.zeros((n, 2)), np.zeros((n, 2)), np.zeros(n), np.zeros((n, 2)), np.zeros(n))
        self._spare = None  # a Pairs that holds the old list while a new one is built (the list's capacity)
        # the part and field kernels loop over all balls and keep ball indices (charges,
        # susceptibilities): one thread, the scene's numbering
        serial = self.scene_parts is not None or self._fields_on or self._lub is not None
        self.threads = 1 if serial else self._thread_count(opt["threads"], n)
        self._sort_every = 0 if serial else self._sort_count(opt["sort_every"], n)
        self._chunks = kern.make_chunks(n, kw, self.threads, max(1024, n // 4))
        self.counters = np.zeros(3, np.int64)  # rebuilds, listed pairs, renumberings
        self.diag = np.zeros(3)  # chamber work [J], angular impulse [N m s], max overlap / radius
        self.imp = np.zeros((max(1024, 4 * n), 7))
        self.imp_n = np.zeros(1, np.int64)
        self.contacts = np.zeros((max(1024, 4 * n) if self._recording else 0, 8))
        self.contacts_n = np.zeros(1, np.int64)
        self.clock = np.zeros(kern.TIMING_SLOTS, np.int64)  # CPU ns of each force term (hertz_kernels)

        # time = origin + k dt, k counted from the origin (-settle time, then 0): the step times
        # never depend on how the steps were split into kernel calls
        self._origin = 0.0
        self._count = 0
        self._steps = 0
        self._pose_override: tuple[float, float, float] | None = None  # angle, offx, offy when settling
        self._started = False
        self._ff = None  # without contacts: (x, v, angle, step count) the parabola starts from

    # -- Backend interface ------------------------------------------------------------------

    @property
    def dt(self) -> float:
        return self._dt

    @property
    def time(self) -> float:
        return self._origin + self._dt * self._count

    @property
    def steps(self) -> int:
        return self._steps

    # -- rigid parts (drumsim.parts; kernels in part_kernels) ---------------------------------

    _PART_STATE = ("px", "pv", "pth", "pw", "pf", "pt", "pvp", "pwp", "px_ref", "pc_n", "pc_i", "pc_h", "pc_on",
                   "pw_h", "pw_on", "pw_side", "pe_h", "pe_on", "pp_h", "pp_on")

    def _init_parts(self, scene: Scene, geom) -> None:
        """Arrays of the rigid parts (:class:`drumsim.parts.SceneParts`), or none."""
        self.scene_parts = None
        if not scene.parts:
            return
        from ..parts import scene_parts_arrays

        sp = self.scene_parts = scene_parts_arrays(scene)
        P, h = sp.n, self._h
        self.px, self.pv = sp.position.copy(), sp.velocity.copy()
        self.pth, self.pw = sp.angle.copy(), sp.spin.copy()
        self.pf, self.pt = np.zeros((P, 2)), np.zeros(P)
        self.pvp, self.pwp = self.pv.copy(), self.pw.copy()
        self.pxt, self.px_ref = self.px.copy(), np.full((P, 2), 1e30)
        self._pmass = np.where(sp.free, sp.mass, 0.0)
        self._pfree = sp.free.astype(np.uint8)
        kc = 64
        self.pc_n, self.pc_i = np.zeros(P, np.int64), np.zeros((P, kc), np.int64)
        self.pc_h, self.pc_on = np.zeros((P * kc, h)), np.zeros((P, kc), np.uint8)
        maxv = int(max(o.n for o in sp.outlines))
        n_s = geom.n_surfaces
        self.pw_h, self.pw_on = np.zeros((P * maxv * n_s, h)), np.zeros(P * maxv * n_s, np.uint8)
        self.pw_side = np.zeros(P * maxv * n_s, np.int8)
        ends: dict[tuple[float, float], int] = {}
        for k, (ax, ay, bx, by) in enumerate(geom.segments):
            for e in ((ax, ay), (bx, by)):
                ends.setdefault((round(e[0], 12), round(e[1], 12)), k)
        self._ends = np.array([[x, y, k] for (x, y), k in ends.items()], float).reshape(-1, 3)
        self.pe_h, self.pe_on = np.zeros((P * len(self._ends), h)), np.zeros(P * len(self._ends), np.uint8)
        self.pp_h, self.pp_on = np.zeros((P * P * maxv, h)), np.zeros(P * P * maxv, np.uint8)
        self._pmaxv = maxv
        self.pcells = np.zeros((3, sp.n_cells, 2))
        self.prows, self.prows_n = np.zeros((1024, 11)), np.zeros(1, np.int64)
        self.penergy = np.zeros(1)

    def _parts(self):
        """The kernels' Parts, or None (no parts: compiled out)."""
        sp = self.scene_parts
        if sp is None:
            return None
        pk = self._pk
        body = pk.Body(self.px, self.pv, self.pth, self.pw, self.pf, self.pt, self._pmass, sp.inertia, self._pfree,
                       sp.material, sp.place, sp.inner, sp.start, sp.rho, sp.stiffness_radius, sp.bound, self.pxt,
                       self.pvp, self.pwp, self.px_ref)
        tables = pk.Tables(sp.feature_start, sp.cell0, sp.ncell, sp.feature_s0, sp.feature_length)
        con = pk.Contacts(self.pc_n, self.pc_i, self.pc_h, self.pc_on, self.pw_h, self.pw_on, self.pw_side, self._ends,
                          self.pe_h,
                          self.pe_on, self.pp_h, self.pp_on, self._pmaxv)
        log = pk.Log(self.pcells, self.prows, self.prows_n, self.geometry.n_surfaces, self.penergy)
        return pk.Parts(body, tables, con, log)

    def take_part_contacts(self):
        from ..result import PartContacts

        if self.scene_parts is None:
            return PartContacts.empty(), np.zeros((3, 0, 2))
        k = int(self.prows_n[0])
        rows = PartContacts.from_rows(self.prows[:k])
        cells = self.pcells.copy()
        self.prows_n[0] = 0
        self.pcells[:] = 0.0
        return rows, cells

    def _part_frame(self) -> PartFrame | None:
        if self.scene_parts is None:
            return None
        return PartFrame(self.px.copy(), self.pth.copy(), self.pv.copy(), self.pw.copy())

    def settle(self, duration: float) -> None:
        m = self.scene.motion
        off = m.offset(0.0)
        self._pose_override = (float(m.angle(0.0)), float(off[0]), float(off[1]))
        self._origin, self._count = -duration, 0
        self._step_to(0.0)
        self._pose_override = None
        self._origin, self._count, self._steps = 0.0, 0, 0
        self.th[:] = 0.0  # ball angles count from t = 0
        self._ff = None  # free flight restarts its parabola at t = 0
        self.diag[:2] = 0.0
        self.imp_n[0] = 0
        self.contacts_n[0] = 0
        self.clock[:] = 0
        for t in (self._drag, self._elec, self._magn):
            if t is not None:
                t.work[0] = 0.0
        if self.scene_parts is not None:
            self.prows_n[0] = 0
            self.pcells[:] = 0.0

    def advance(self, t_end: float) -> None:
        self._step_to(t_end)

    def frame(self) -> Frame:
        path = self._path(np.array([self.time]))
        e = 0.0
        if self._contact_on:
            k = self._k
            e = k.elastic_energy(self._balls(), k.pose_at(path, 0), self._normal(), self._friction(),
                                 self._pairs(), self._walls())
            if self.scene_parts is not None:
                e += float(self.penergy[0])  # the part contacts' springs at the last force evaluation
        return Frame(time=self.time, positions=self._scene_order(self.x), velocities=self._scene_order(self.v),
                     angles=self._scene_order(self.th), spins=self._scene_order(self.w), chamber_angle=float(path.ang[0]),
                     chamber_offset=np.array([path.offx[0], path.offy[0]]),
                     chamber_angular_velocity=float(path.om[0]), chamber_velocity=np.array([path.vx[0], path.vy[0]]),
                     elastic_energy=float(e), chamber_work=float(self.diag[0]),
                     chamber_angular_impulse=float(self.diag[1]), effect_work=self._effect_work(),
                     parts=self._part_frame())

    def _effect_work(self) -> float:
        """The cumulative work [J] of the drag, electrostatic and magnetic forces (NaN without them)."""
        terms = [t for t in (self._drag, self._elec, self._magn) if t is not None]
        return float(sum(t.work[0] for t in terms)) if terms else math.nan

    def time_step_bounds(self) -> tuple[dict[str, float], float]:
        """The steps [s] each bound allows (the automatic dt is the smallest) and the impact speed
        [m/s] the contact time was taken at (:func:`drumsim.plan`)."""
        opt, lim = self.option_values, self.limits
        bounds = {f"contact time: {opt['dt_fraction']:g} t_c (Hertz, at {lim['impact_speed']:.3g} m/s)":
                  opt["dt_fraction"] * lim["contact_time"],
                  f"Rayleigh: {opt['rayleigh_fraction']:g} T_R (smallest ball)": opt["rayleigh_fraction"] * lim["rayleigh_time"]}
        if math.isfinite(lim["drag_time"]):
            bounds[f"drag: {DRAG_STEP_FRACTION:g} tau_d (relaxation time)"] = DRAG_STEP_FRACTION * lim["drag_time"]
        return bounds, lim["impact_speed"]

    def take_impacts(self) -> Impacts:
        """Contacts begun since the last call, in the scene's ball numbering, sorted by (time, i,
        kind, j, x): an order that does not depend on the kernels' numbering."""
        k = int(self.imp_n[0])
        rows = self._rows_in_scene_order(self.imp[:k], 1, 2, 3)
        rows = rows[np.lexsort((rows[:, 5], rows[:, 2], rows[:, 3], rows[:, 1], rows[:, 0]))]
        self.imp_n[0] = 0
        return Impacts(time=rows[:, 0].copy(), i=rows[:, 1].astype(np.int64), j=rows[:, 2].astype(np.int64),
                       kind=rows[:, 3].astype(np.int64), normal_speed=rows[:, 4].copy(), position=rows[:, 5:7].copy())

    def take_contact_forces(self) -> ContactForces | None:
        """Contacts finished since the last call, with option ``record_contact_forces`` (else None)."""
        if not self._recording:
            return None
        k = int(self.contacts_n[0])
        rows = self._rows_in_scene_order(self.contacts[:k], 2, 3, 4)
        rows = rows[np.lexsort((rows[:, 0], rows[:, 3], rows[:, 4], rows[:, 2], rows[:, 1]))]  # end, i, kind, j, start
        self.contacts_n[0] = 0
        return ContactForces(start=rows[:, 0].copy(), end=rows[:, 1].copy(), i=rows[:, 2].astype(np.int64),
                             j=rows[:, 3].astype(np.int64), kind=rows[:, 4].astype(np.int64),
                             peak_normal_force=rows[:, 5].copy(), normal_impulse=rows[:, 6].copy(),
                             tangential_impulse=rows[:, 7].copy())

    def meta(self) -> dict[str, Any]:
        from .field_kernels import terms_meta

        return {
            "options": dict(self.option_values),
            "effects": list(self.scene.effects),
            **self._cost_meta(),
            **terms_meta(self.scene, self.balls, self._drag, self._elec, self._magn),
            "contact_model": "Hertz + Tsuji damping (gamma solved from e, clipped at 0) + Mindlin spring with"
                             " Coulomb limit on the spring, dashpot only while sticking"
                             " + constant directional rolling torque",
            "integrator": "velocity Verlet",
            "dt_auto": auto_time_step(self.limits, self.option_values),
            **self.limits,
            "skin": self.skin,
            "neighbor_rebuilds": int(self.counters[0]),
            "listed_pairs": int(self.counters[1]),
            "renumberings": int(self.counters[2]),
            "threads": self.threads,
            "max_overlap_ratio": float(self.diag[2]),
            "damping_gamma": {f"{self.scene.materials[a].name}-{self.scene.materials[b].name}": self.gamma[a, b]
                              for a in range(len(self.scene.materials)) for b in range(a, len(self.scene.materials))},
        }

    #: the checkpoint: every array in the kernels' numbering (``order`` (N,): kernel ball k is scene
    #: ball order[k]; radii, masses, inertias and materials follow from it), the pair list and the
    #: wall candidates with their histories, the reference positions of the last rebuild, counters
    #: (rebuilds, listed pairs, renumberings) and diagnostics; ``clock``: time origin [s], steps
    #: since it, started, steps of the run
    _STATE = ("x", "v", "th", "w", "acc", "alpha", "nb_start", "nb_j", "nb_h", "nb_on", "wc_n", "wc_s", "wc_h",
              "wc_on", "x_ref", "xb_ref", "counters", "diag", "order")

    def _cost_meta(self) -> dict[str, Any]:
        """The effects the step evaluated and the share of its CPU time each took (from the
        kernel's clock, every TIMING_STRIDE-th step)."""
        k, c = self._k, self.clock
        ran = [e for e in self.scene.effects if e in self.supported_effects]
        out: dict[str, Any] = {"effects_ran": ran, "effect_cost_steps": int(c[k.T_SAMPLES])}
        total = float(c[k.T_STEP])
        if total <= 0.0:
            return out
        slots = {"gravity": k.T_GRAVITY, "drag": k.T_DRAG, "electrostatic": k.T_ELECTRIC, "magnetic": k.T_MAGNETIC,
                 "contact": k.T_CONTACT}
        share = {name: float(c[slot]) / total for name, slot in slots.items() if name in ran}
        share["other"] = max(0.0, 1.0 - sum(share.values()))
        out["effect_cost"] = share
        out["effect_cost_note"] = ("share of the CPU time of a step (every %d-th step timed): contact includes "
                                   "friction and rolling (one loop); other: integration, neighbour lists, the "
                                   "initialisation of the sums without gravity" % k.TIMING_STRIDE)
        return out

    def state(self) -> dict[str, np.ndarray]:
        out = {k: getattr(self, k).copy() for k in self._STATE}
        if self.scene_parts is not None:
            out.update({k: getattr(self, k).copy() for k in self._PART_STATE})
        out["clock"] = np.array([self._origin, float(self._count), float(self._started), float(self._steps)])
        out["charges"] = self.q.copy()
        out["effect_work"] = np.array([t.work[0] if t is not None else 0.0 for t in (self._drag, self._elec, self._magn)])
        if self._ff is not None:
            out.update(ff_x=self._ff[0].copy(), ff_v=self._ff[1].copy(), ff_th=self._ff[2].copy(),
                       ff_count=np.array([self._ff[3]]))
        return out

    def _check_state(self, state: dict[str, np.ndarray]) -> None:
        """Refuse a state that is not of this scene's balls and surfaces before it is used: the
        kernels index arrays with it, and a foreign neighbour list would read out of bounds."""
        n, n_surf = len(self.r), self.geometry.n_surfaces
        missing = [k for k in (*self._STATE, "clock") if k not in state]
        if missing:
            raise BackendError(f"backend 'hertz': the state lacks {', '.join(missing)}")
        expect = {"x": (n, 2), "v": (n, 2), "th": (n,), "w": (n,), "acc": (n, 2), "alpha": (n,), "x_ref": (n, 2),
                  "xb_ref": (n, 2), "nb_start": (n + 1,), "wc_n": (n,), "clock": (4,), "order": (n,)}
        for k, shape in expect.items():
            if np.shape(state[k]) != shape:
                raise BackendError(f"backend 'hertz': the state's {k} has shape {np.shape(state[k])}, this scene "
                                   f"needs {shape} ({n} balls): it is another scene's state")
        if not np.array_equal(np.sort(np.asarray(state["order"])), np.arange(n)):
            raise BackendError("backend 'hertz': the state's ball numbering (order) is not a permutation of "
                               f"its {n} balls")
        start, j = np.asarray(state["nb_start"]), np.asarray(state["nb_j"])
        cap = len(j)
        ok = (start[0] == 0 and np.all(np.diff(start) >= 0) and start[-1] <= cap
              and len(state["nb_h"]) == cap and len(state["nb_on"]) == cap
              and np.all((j[:start[-1]] >= 0) & (j[:start[-1]] < n)))
        wc_s, wc_n = np.asarray(state["wc_s"]), np.asarray(state["wc_n"])
        ok = ok and wc_s.ndim == 2 and len(wc_s) == n and np.all((wc_n >= 0) & (wc_n <= wc_s.shape[1]))
        used = np.arange(wc_s.shape[1] if wc_s.ndim == 2 else 0)[None, :] < wc_n[:, None]
        ok = ok and np.all((wc_s[used] >= 0) & (wc_s[used] < n_surf)) and len(state["wc_h"]) == wc_s.size \
            and np.shape(state["wc_on"]) == wc_s.shape
        if not ok:
            raise BackendError("backend 'hertz': the state's neighbour or wall lists do not fit this scene "
                               f"({n} balls, {n_surf} surfaces): it is another scene's state")

    def restore(self, state: dict[str, np.ndarray]) -> None:
        state = dict(state)
        if "nb_xi" in state:  # a checkpoint written before histories were rows (808f008 and earlier)
            state["nb_h"] = np.asarray(state.pop("nb_xi"))[:, None]
            state["wc_h"] = np.asarray(state.pop("wc_xi")).reshape(-1, 1)
            now, steps, started = state["clock"][:3]
            state["clock"] = np.array([now, 0.0, started, steps])
            state["counters"] = np.asarray(state["counters"])[:2]
        if "order" not in state:  # written before the balls were renumbered (368558a and earlier)
            state["order"] = np.arange(len(state["x"]), dtype=np.int64)
            state["counters"] = np.concatenate([np.asarray(state["counters"])[:2], [0]]).astype(np.int64)
        self._check_state(state)
        for k in self._STATE + (self._PART_STATE if self.scene_parts is not None else ()):
            setattr(self, k, np.array(state[k]))
        # the constant per-ball arrays in the checkpoint's numbering, in place (the kernels' tuples share them)
        for mine, scene in zip((self.r, self.m, self.inertia, self.mat), self._scene_balls):
            mine[:] = scene[self.order]
        if self.scene_parts is not None:
            self.pxt = self.px.copy()
        self._ff = None
        if "ff_x" in state:
            self._ff = (np.array(state["ff_x"]), np.array(state["ff_v"]), np.array(state["ff_th"]),
                        int(state["ff_count"][0]))
        if self.nb_h.shape[-1] != self._h or self.wc_h.shape[-1] != self._h:
            raise BackendError(f"backend 'hertz': the checkpoint keeps {self.nb_h.shape[-1]} history values a "
                               f"contact, this run {self._h} (record_contact_forces must be as it was)")
        self._origin, count, started, steps = state["clock"]
        self._count, self._started, self._steps = int(count), bool(started), int(steps)
        if "charges" in state:  # in place: the electrostatic term holds this array
            self.q[:] = state["charges"]
            for t, w in zip((self._drag, self._elec, self._magn), state["effect_work"]):
                if t is not None:
                    t.work[0] = w

    # -- internals --------------------------------------------------------------------------

    def _balls(self):
        return self._k.Balls(self.x, self.v, self.th, self.w, self.acc, self.alpha, self.r, self.m, self.inertia,
                             self.mat)

    def _normal(self):
        return self._k.Normal(self.estar, self.gamma)

    def _friction(self):
        return self._k.Friction(self.gstar, self.mu) if self._friction_on else None

    def _pairs(self):
        if len(self.nb_k) != len(self.nb_j):  # grown or restored: each kernel call fills it from the list
            self.nb_k = np.zeros((len(self.nb_j), self._pair_columns()))
        return self._k.Pairs(self.nb_start, self.nb_j, self.nb_h, self.nb_on, self.nb_k)

    def _pair_columns(self) -> int:
        """Columns of the pairs' constants this run's contacts read (hertz_kernels.CONTACT_CONSTANTS)."""
        k = self._k
        return k.PAIR_CONSTANTS if self._rolling_on or self._lub is not None else k.CONTACT_CONSTANTS

    def _walls(self):
        return self._k.Walls(self.seg, self.conc, self.conv, self.surf_mat, self.surf_class,
                             self.wc_n, self.wc_s, self.wc_h, self.wc_on)

    def _log(self):
        return self._k.Log(self.imp, self.imp_n, self.diag, self.counters)

    def _record(self):
        return self._k.ContactLog(self.contacts, self.contacts_n) if self._recording else None

    def _path(self, t: np.ndarray):
        """The chamber at times t (n,) [s]: a kernel Path of angle, offset x, y, angular velocity,
        velocity x, y."""
        k = self._k
        if self._pose_override is not None:
            a, ox, oy = self._pose_override
            z = np.zeros(len(t))
            return k.Path(t, z + a, z + ox, z + oy, z, z.copy(), z.copy(), z.copy(), z.copy(), z.copy())
        m = self.scene.motion
        off, vel = np.atleast_2d(m.offset(t)), np.atleast_2d(m.velocity(t))
        al, ax, ay = chamber_acceleration(m, t)
        return k.Path(t, np.asarray(m.angle(t), float) + 0.0 * t, off[:, 0].copy(), off[:, 1].copy(),
                      np.asarray(m.angular_velocity(t), float) + 0.0 * t, vel[:, 0].copy(), vel[:, 1].copy(),
                      al, ax, ay)

    def _neighbours(self):
        k = self._k
        cap = len(self.nb_j)
        n = len(self.x)
        if self._spare is None or len(self._spare.j) != cap:
            self._spare = k.Pairs(np.zeros(n + 1, np.int64), np.zeros(cap, np.int64), np.zeros((cap, self._h)),
                                  np.zeros(cap, np.uint8), np.zeros((0, k.PAIR_CONSTANTS)))
        return k.Neighbours(self.skin, self.option_values["neighbor_search"] == "cells" and n > 0,
                            self.x_ref, self.xb, self.xb_ref, self._spare, self.order,
                            self._sort_every)

    def _chunk_data(self):
        """(Chunks, Edges, WallLog) for this thread count and the wall candidates' width."""
        k, (ch, eg, wl) = self._k, self._chunks
        n, kw = self.wc_s.shape
        if len(ch.flag) != self.threads or (self.threads > 1 and len(wl.row) != n * kw):
            self._chunks = k.make_chunks(n, kw, self.threads, max(len(eg.q) if eg is not None else 0, 1024, n // 4))
        return self._chunks

    @staticmethod
    def _thread_count(value, n: int) -> int:
        """Threads for option ``threads`` (a count, or 'auto': see AUTO_BALLS_PER_THREAD)."""
        if value != "auto":
            return int(value)
        import numba

        want = min(AUTO_THREADS_MAX, numba.config.NUMBA_NUM_THREADS, n // AUTO_BALLS_PER_THREAD)
        return int(max(1, min(want, _idle_cores() + 1)))

    @staticmethod
    def _sort_count(value, n: int) -> int:
        """Rebuilds between renumberings for option ``sort_every`` (0: never; 'auto': AUTO_SORT_*)."""
        if value != "auto":
            return int(value)
        return AUTO_SORT_EVERY if n >= AUTO_SORT_BALLS else 0

    def _threaded(self):
        """The kernels' ``threaded`` argument (None: the chunks in turn in this thread) and the numba
        thread count to set for the call (0: leave it)."""
        if self.threads == 1:
            return None, 0
        import numba

        return True, min(self.threads, numba.config.NUMBA_NUM_THREADS)

    def _scene_numbering(self) -> None:
        """Renumber the kernels' balls back into the scene's order (``order`` the identity): every
        per-ball array, the pair list and the wall candidates with their histories."""
        k = self._k
        inv = self.order.copy()  # kernel ball o becomes ball inv[o]
        nbr = self._neighbours()
        k.renumber(np.argsort(inv), self._balls(), self._scratch, nbr, self._walls())
        k.translate_pairs(self._pairs(), inv, nbr.spare)
        k.copy_pairs(nbr.spare, self._pairs())

    def _scene_order(self, a: np.ndarray) -> np.ndarray:
        """A per-ball array (N, ...) of the kernels' numbering in the scene's (a copy)."""
        out = np.empty_like(a)
        out[self.order] = a
        return out

    def _rows_in_scene_order(self, rows: np.ndarray, ci: int, cj: int, ckind: int) -> np.ndarray:
        """Record rows (copied) with their ball indices (columns ci, cj; cj only for ball-ball rows,
        kind 0) in the scene's numbering, a ball-ball row's ends ordered i < j (its speed, point and
        impulses do not depend on which end is i)."""
        rows = rows.copy()
        i = self.order[rows[:, ci].astype(np.int64)]
        ball = rows[:, ckind] == 0
        j = rows[:, cj].astype(np.int64)
        j[ball] = self.order[j[ball]]
        rows[:, ci] = np.where(ball, np.minimum(i, j), i)
        rows[:, cj] = np.where(ball, np.maximum(i, j), j)
        return rows

    def _initial_forces(self) -> None:
        """Forces at the start, so that the first half kick has them."""
        self._started = True
        k = self._k
        if not (self._contact_on or self._fields_on):
            self.acc[:] = self._g
            return
        path = self._path(np.array([self.time]))
        pose = k.pose_at(path, 0)
        s = self._scratch
        s.xt[:], s.vp[:], s.wp[:] = self.x, self.v, self.w
        if self._contact_on:
            k.body_positions(s.xt, pose, self.xb)
            while True:
                status = k.rebuild(self._balls(), s, self._neighbours(), self._pairs(), self._walls(), self.counters,
                                   self._normal(), self._friction(), None, 1)
                if status == k.DONE:
                    break
                self._grow(status)
        room = self.nb_start[-1] + self.wc_s.size
        while len(self.imp) < self.imp_n[0] + room:
            self._grow(k.IMPACTS_FULL)
        while self._recording and len(self.contacts) < self.contacts_n[0] + room:
            self._grow(k.CONTACTS_FULL)
        parts = self._parts()
        if parts is not None:
            self._pk.fixed_poses(parts.body, pose, self.px)
            self.pxt[:] = self.px
            while not self._pk.build_candidates(self.x, self.r, self.skin, parts.body, parts.contacts):
                self._grow(self._pk.PART_CANDIDATES_FULL)
                parts = self._parts()
        works = [t.work[0] for t in (self._drag, self._elec, self._magn) if t is not None]
        threaded, nthreads = self._threaded()
        while True:
            with _numba_threads(nthreads):
                status = k.compute_forces(self.time, self._dt, self._balls(), s, pose, self._g[0], self._g[1],
                                          self._normal() if self._contact_on else None, self._friction(),
                                          self.mur if self._rolling_on else None, self._pairs(), self._walls(),
                                          self._neighbours(), self._log(), self._record(), *self._chunk_data(),
                                          threaded, parts, self._lub, self._drag, self._elec, self._magn)
            if status == k.DONE:
                break
            self._grow(status)
        for t, w in zip([t for t in (self._drag, self._elec, self._magn) if t is not None], works):
            t.work[0] = w  # these forces start the first step; the work is counted by the steps

    def _grow(self, status: int) -> None:
        """More room after a kernel call stopped with ``status``."""
        k = self._k
        if status == k.REBUILD_OVERFLOW:
            cap = max(2 * len(self.nb_j), int(1.5 * self.counters[1]) + 64)
            for name in ("nb_j", "nb_h", "nb_on"):
                old = getattr(self, name)
                new = np.zeros((cap,) + old.shape[1:], old.dtype)
                new[:len(old)] = old
                setattr(self, name, new)
        elif status == k.WALLS_OVERFLOW:
            n, kw = self.wc_s.shape
            for name in ("wc_s", "wc_on"):
                old = getattr(self, name)
                new = np.zeros((n, 2 * kw), old.dtype)
                new[:, :kw] = old
                setattr(self, name, new)
            h = np.zeros((n, 2 * kw, self._h))
            h[:, :kw] = self.wc_h.reshape(n, kw, self._h)
            self.wc_h = h.reshape(n * 2 * kw, self._h)
        elif status == k.IMPACTS_FULL:
            self.imp = np.concatenate([self.imp, np.zeros_like(self.imp)])
        elif status == k.CONTACTS_FULL:
            self.contacts = np.concatenate([self.contacts, np.zeros_like(self.contacts)])
        elif status == k.EDGES_FULL:
            n, kw = self.wc_s.shape
            self._chunks = k.make_chunks(n, kw, self.threads, 2 * len(self._chunks[1].q))
        elif status == self._pk.PART_CANDIDATES_FULL:
            p, kc = self.pc_i.shape
            for name in ("pc_i", "pc_on"):
                old = getattr(self, name)
                new = np.zeros((p, 2 * kc), old.dtype)
                new[:, :kc] = old
                setattr(self, name, new)
            h = np.zeros((p, 2 * kc, self._h))
            h[:, :kc] = self.pc_h.reshape(p, kc, self._h)
            self.pc_h = h.reshape(p * 2 * kc, self._h)
        elif status == self._pk.PART_ROWS_FULL:
            self.prows = np.concatenate([self.prows, np.zeros_like(self.prows)])

    def _step_to(self, t_end: float) -> None:
        if not self._started:
            self._initial_forces()
        n_total = int(math.ceil((t_end - self.time) / self._dt - 1e-9))
        if n_total <= 0:
            return
        start = self._snapshot()  # to find, on a breach, the step and the contact that caused it
        chunk = self.option_values["chunk"]
        while n_total > 0:
            n_total -= self._run(min(chunk, n_total))
            if self._unhealthy():
                self._raise_unhealthy(start)

    def _run(self, n: int) -> int:
        """One kernel call of up to ``n`` steps (fewer if a buffer filled, which it then grows);
        returns the steps taken."""
        k = self._k
        # step times from the global step count: origin + (count + 1..n) dt
        path = self._path(self._origin + self._dt * np.arange(self._count + 1, self._count + n + 1, dtype=float))
        if not (self._contact_on or self._fields_on):
            done, status = self._free_flight(n), k.DONE
        else:
            threaded, nthreads = self._threaded()
            with _numba_threads(nthreads):
                done, status = k.run_steps(n, self._dt, path, self._balls(), self._g[0], self._g[1],
                                           self._normal() if self._contact_on else None, self._friction(),
                                           self.mur if self._rolling_on else None, self._pairs(), self._walls(),
                                           self._neighbours(), self._log(), self._record(), self._scratch,
                                           *self._chunk_data(), threaded, self._parts(), self._lub, self._drag,
                                           self._elec, self._magn, self.clock)
        self._count += done
        self._steps += done
        if status != k.DONE:
            self._grow(status)
        return done

    def _free_flight(self, n: int) -> int:
        """No contacts: the exact parabola, n steps on (velocity Verlet is exact for constant force),
        from the state at step ``_ff[3]`` (the start, and t = 0), so that how the steps are split
        into calls does not change the round-off."""
        if self._ff is None:
            self._ff = (self.x.copy(), self.v.copy(), self.th.copy(), self._count)
        x0, v0, th0, c0 = self._ff
        t = (self._count + n - c0) * self._dt
        self.x[:] = x0 + t * v0 + 0.5 * t * t * np.asarray(self._g)
        self.v[:] = v0 + t * np.asarray(self._g)
        self.th[:] = th0 + t * self.w
        if self.scene_parts is not None:  # free parts fly too, step by step; fixed ones keep their start
            free, g = self.scene_parts.free, np.asarray(self._g)
            self.px[free] += n * self._dt * self.pv[free] + 0.5 * (n * self._dt) ** 2 * g
            self.pv[free] += n * self._dt * g
            self.pth[free] += n * self._dt * self.pw[free]
        return n

    # -- health: the backend's own guard, between frames (drumsim.health checks every frame) ----

    @property
    def overlap_limit(self) -> float:
        """The largest overlap / radius accepted (option ``max_overlap``)."""
        return float(self.option_values["max_overlap"])

    @property
    def max_overlap_ratio(self) -> float:
        """The largest overlap / radius of any contact so far, settling included (from the kernel)."""
        return float(self.diag[2])

    def _snapshot(self) -> dict[str, np.ndarray]:
        out = self.state()
        out["imp_n"] = self.imp_n.copy()
        out["contacts_n"] = self.contacts_n.copy()
        return out

    def _unhealthy(self) -> bool:
        return bool(self.diag[2] > self.option_values["max_overlap"]) or not (
            np.isfinite(self.x).all() and np.isfinite(self.v).all())

    def _raise_unhealthy(self, start: dict[str, np.ndarray]) -> None:
        """Replay from ``start`` (the state when this advance began: the step times are global, so
        the replay takes the very same steps) to the first step that breaks the guard, and raise a
        HealthError naming that step's worst contact and what would help."""
        from ..errors import HealthError
        from ..health import Breach, describe, worst_contact

        target = self._count
        chunk = self.option_values["chunk"]
        self._restore_snapshot(start)
        before = start
        while self._count < target and not self._unhealthy():
            before = self._snapshot()
            self._run(min(chunk, target - self._count))
        self._restore_snapshot(before)
        while self._count < target and not self._unhealthy():
            self._run(1)
        self._scene_numbering()  # ball indices below (breach, advice) are the scene's
        t = self.time
        if not (np.isfinite(self.x).all() and np.isfinite(self.v).all()):
            bad = ~(np.isfinite(self.x).all(axis=1) & np.isfinite(self.v).all(axis=1))
            i = int(np.flatnonzero(bad)[0])
            breach = Breach("non-finite", t, i, math.nan, math.nan, detail="position or velocity")
        else:
            path = self._path(np.array([t]))
            c = worst_contact(self.x, self.v, self.r, self.geometry, float(path.ang[0]),
                              np.array([path.offx[0], path.offy[0]]), float(path.om[0]),
                              np.array([path.vx[0], path.vy[0]]))
            if c is None:  # cannot happen when the guard tripped at this step; say what is known
                breach = Breach("overlap", t, None, float(self.diag[2]), self.overlap_limit)
            else:
                other = ("ball", c.j) if c.kind == 0 else ({1: "ball-wall", 2: "ball-part"}[c.kind], c.j)
                breach = Breach("overlap", t, c.i, c.ratio, self.overlap_limit, other=other,
                                position=(float(self.x[c.i, 0]), float(self.x[c.i, 1])), closing_speed=c.closing_speed)
        raise HealthError("backend 'hertz': " + describe(breach, self.scene, self.r, self.balls.species,
                                                          self.health_advice(breach), settling=t < 0), breach)

    def _restore_snapshot(self, snap: dict[str, np.ndarray]) -> None:
        self.restore(snap)
        self.imp_n[:] = snap["imp_n"]
        self.contacts_n[:] = snap["contacts_n"]

    def health_advice(self, breach) -> str:
        """What would help, from the physics of the contact that tripped ``breach``
        (:class:`drumsim.health.Breach`): a smaller step if the contact is resolved in too few steps,
        a stiffer material or a smaller radius ratio if Hertz itself gives that overlap."""
        from ..effects.contact import hertz_contact_time, hertz_max_overlap, hertz_stiffness

        dt, lim = self._dt, self.limits
        opt = self.option_values
        if dt > lim["dt_limit"]:
            return (f"the step dt = {dt:.4g} s is above the stable limit {lim['dt_limit']:.4g} s for this scene "
                    f"(forced by option debug_unchecked_dt): use dt <= {lim['dt_limit']:.4g} s, or leave dt to "
                    f"the backend ({auto_time_step(lim, opt):.4g} s)")
        if breach.kind != "overlap" or breach.ball is None or breach.other is None:
            return (f"a smaller step: dt <= {0.5 * dt:.4g} s (now {dt:.4g} s): options={{'dt_fraction': "
                    f"{0.5 * opt['dt_fraction']:g}}}, or a higher options={{'impact_speed': ...}} than the "
                    f"{lim['impact_speed']:.3g} m/s the step was chosen for")
        i = breach.ball
        mi = int(self.mat[i])
        if breach.other[0] == "ball":
            j = breach.other[1]
            m_star = effective_mass(self.m[i], self.m[j])
            r_star = effective_radius(self.r[i], 1.0 / self.r[j])
            e_star = self.estar[mi, int(self.mat[j])]
            r_small, r_big = min(self.r[i], self.r[j]), max(self.r[i], self.r[j])
            heavy = max(self.m[i], self.m[j]) / min(self.m[i], self.m[j])
        else:
            sid = breach.other[1]
            curv = self._surface_curvature(sid)
            m_star, r_star = self.m[i], effective_radius(self.r[i], curv)
            e_star = self.estar[mi, int(self.surf_mat[sid])]
            r_small, r_big, heavy = self.r[i], self.r[i], 1.0
        n0 = hertz_stiffness(e_star, r_star)
        delta = breach.value * r_small
        # the contact's own period now: k = dF/d(delta) = 1.5 N0 sqrt(delta)
        period = 2 * math.pi * math.sqrt(m_star / (1.5 * n0 * math.sqrt(delta))) if delta > 0 else math.inf
        approach = self._approach_speed(i, breach.other)
        limit = self.overlap_limit
        said = (f"closing at {approach:.3g} m/s when it began, where Hertz alone gives "
                f"{100 * hertz_max_overlap(m_star, n0, approach) / r_small:.3g} %" if approach else "a lasting contact")
        if period / dt < 20.0:  # the integrator does not follow the contact: the step is the cause
            speed = max(approach or 0.0, max(breach.closing_speed, 0.0))
            need = period / 60.0  # the resolution the automatic step gives a contact at its speed
            how = (f"options={{'impact_speed': {speed:.3g}}}" if speed > lim["impact_speed"] else
                   f"options={{'dt_fraction': {opt['dt_fraction'] * need / dt:.3g}}}")
            return (f"a smaller step: this contact ({said}; the step was chosen for impacts up to "
                    f"{lim['impact_speed']:.3g} m/s) oscillates in {period / dt:.3g} steps at dt = {dt:.4g} s, too few "
                    f"to follow it. Use dt <= {need:.3g} s ({how})")
        # Hertz itself gives this overlap: the contact is too soft for its load or impact
        target = 0.5 * limit * r_small
        stiffer = e_star * (delta / target) ** 1.5  # a load: delta ~ E*^(-2/3)
        tips = [f"a stiffer material (the step follows this contact: {period / dt:.3g} steps a period; {said}, the "
                f"rest is the load it carries): E* = {e_star:.3g} Pa here (ball {i}'s '{self.scene.materials[mi].name}' "
                f"against {'ball ' + str(breach.other[1]) if breach.other[0] == 'ball' else 'the ' + breach.other[0][5:]}); "
                f"E* above {stiffer:.3g} Pa halves this contact's overlap to {50 * limit:.3g} % (contacts under more "
                "load need more)"]
        # the load: the heaviest ball pressing on the small one of the contact
        small = i if breach.other[0] != "ball" or self.r[i] <= self.r[breach.other[1]] else breach.other[1]
        d = np.hypot(*(self.x - self.x[small]).T)
        touching = np.flatnonzero((d < self.r + self.r[small]) & (np.arange(len(self.r)) != small))
        if len(touching):
            k = int(touching[np.argmax(self.m[touching])])
            heavy = max(heavy, float(self.m[k] / self.m[small]))
            r_big = max(r_big, float(self.r[k]))
        if r_big / r_small >= 3.0 or heavy >= 10.0:  # then the ratio is what helps most: said first
            tips.insert(0, f"a smaller radius ratio: ball {small} (r = {self.r[small]:.3g} m) carries a ball "
                           f"{heavy:.3g} times its mass ({r_big / r_small:.3g} : 1 in radius)")
        tips.append(f"or, if an overlap of {100 * breach.value:.3g} % of the radius is acceptable, a larger option "
                    f"max_overlap (now {100 * limit:.3g} %); a smaller step would not help (Hertz gives this "
                    "overlap at any step)")
        return "; ".join(tips)

    def _surface_curvature(self, sid: int) -> float:
        """Signed curvature [1/m] of surface ``sid`` for R* (segments and vertices 0)."""
        n_seg, n_conc = len(self.seg), len(self.conc)
        if sid < n_seg:
            return 0.0
        if sid < n_seg + n_conc:
            return -1.0 / float(self.conc[sid - n_seg, 2])
        return 1.0 / float(self.conv[sid - n_seg - n_conc, 2])

    def _approach_speed(self, i: int, other: tuple[str, int]) -> float | None:
        """The closing speed [m/s] at first touch of the contact of ball ``i`` with ``other``, from
        the contacts begun since the last frame (None if it began before)."""
        rows = self.imp[:int(self.imp_n[0])]
        kind = 0 if other[0] == "ball" else (1 if other[0] == "ball-wall" else 2)
        j = other[1]
        hit = (rows[:, 3] == kind) & (((rows[:, 1] == i) & (rows[:, 2] == j)) |
                                      ((kind == 0) & (rows[:, 1] == j) & (rows[:, 2] == i)))
        return float(rows[hit, 4][-1]) if hit.any() else None
