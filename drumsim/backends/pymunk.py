"""The pymunk backend: rigid balls with impulse contacts (Chipmunk2D through pymunk 7).

An independent check on the Hertz solver: the same scene, the same sphere masses and inertias
(I = 2/5 m r^2, not pymunk's disk default), the same chamber geometry and motion, but contacts
resolved as velocity constraints (restitution and Coulomb friction per contact, no contact
stiffness). What the adapter does, per step of ``dt``:

1. chamber: ONE kinematic body; its velocity and angular velocity are set to the secant of the
   analytic motion, ``(pose(t + dt) - pose_body) / dt``, so that pymunk's own integration lands
   on the analytic pose at the end of the step and contacts see the wall's velocity;
2. rolling (if asked): a torque per ball from :func:`drumsim.effects.rolling.rolling_resistance_torque`
   with the normal force of each contact from the previous step's impulse / dt; drag, electrostatic
   and magnetic forces (if asked): the compiled terms the Hertz backend uses
   (:mod:`drumsim.backends.field_kernels`), evaluated at the positions the step will move the
   balls to (x + h v: pymunk moves positions first, then applies forces to velocities, so this is
   symplectic Euler) and the velocities before it, set as the bodies' forces and torques;
3. ``space.step(dt)`` (``substeps`` times, dt / substeps each);
4. the bodies' state and the arbiters read in bulk, only the fields needed (in place in
   Chipmunk's structs where that is verified, else through ``pymunk.batch``: the bodies, and the
   torques of step 2, :mod:`drumsim.backends.pymunk_bodies`, option ``body_transfers``; the
   arbiters, :mod:`drumsim.backends.pymunk_arbiters`, option ``arbiter_reads``), and
   reduced by one compiled kernel (:mod:`drumsim.backends.pymunk_kernels`): the chamber's
   work and angular impulse from the balls' momentum balance, new contacts as
   :class:`~drumsim.result.Impacts` rows, the next rolling torques.

What that costs over raw pymunk is measured by ``comparisons/bench_backends.py``; per-contact
Python callbacks are avoided (a ``begin`` callback alone cost ~2.5 us a new contact, and a
settled bed of 2000 balls makes 20-50 new contacts a step).

Chamber shape (from :func:`drumsim.geometry.chamber_geometry`, the one source of it): polygon sides
exactly; a circular drum as ``n`` segments, ``n`` the smallest count whose sagitta is at most
``sagitta_fraction`` of the smallest ball radius; the enclosing wall's segments are
``wall_thickness`` radii thick and pushed outwards so that their inner face is where the wall is;
lifters and explicit walls as segments of zero thickness (two-sided, as in the geometry);
obstacles as circles on the same body.

Material mapping. pymunk gives a contact the *product* of its two shapes' elasticity and friction.
Each ball material and each wall material gets its own shape value, fitted (least squares on the
logarithms) so that the products equal the scene's pair values ``scene.pair(a, b)``; where a
product cannot match (several ball materials under the arithmetic-mean pair rule), a pre_solve
handler sets the arbiter's values for that pair of collision types only.

pymunk has no swept collision: the step is chosen so that no ball moves more than
``step_fraction`` of the smallest radius per step at the highest expected speed (the estimate of
:func:`drumsim.backends.base.expected_impact_speed`, shared with the Hertz backend), and a user ``dt`` above half a radius per step is
refused.
"""
from __future__ import annotations

import math
import time
from typing import Any, ClassVar

import numpy as np

from ..errors import BackendError, TimeStepError
from ..initial import InitialBalls, scene_geometry
from ..result import Impacts
from ..scene import Scene
from .base import (Backend, BackendOption, Frame, PartFrame, drag_relaxation_time, expected_impact_speed, in_range,
                   whole_number)
from .pymunk_bodies import body_transfers

#: A user dt is refused above this travel per step, in smallest radii: past one radius a ball's
#: centre can cross a zero-thickness lifter or another ball within one step; half of that leaves
#: room for the speed estimate being low by 2x.
MAX_STEP_FRACTION = 0.5
#: the automatic step's fraction of the drag's relaxation time, and the largest a user dt may take
#: (explicit drag on the velocity before the step is stable below 2 tau_d)
DRAG_STEP_FRACTION, MAX_DRAG_FRACTION = 0.1, 0.5

#: pymunk's contacts are rigid: it ignores stiffness (youngs_modulus). Where Hertz would let
#: contacts overlap by more than this fraction of the radius at the expected impact speed, the
#: stiffness matters (soft contacts last long and let the bed compress) and the backend says so.
STIFFNESS_MATTERS = 0.1


# ---------------------------------------------------------------------------------------------
# Material mapping


def fit_products(pairs: dict[tuple[str, str], float]) -> tuple[dict[str, float], dict[tuple[str, str], float]]:
    """Shape values x whose products x_a x_b equal the pair values, as far as they can.

    ``pairs`` maps (shape key a, shape key b) -> target >= 0. Returns (values per shape key,
    the pairs whose product misses its target by more than 1e-9 relative: target). Least squares
    on log x over the positive targets; a key whose every target is 0 gets 0.
    """
    keys = sorted({k for p in pairs for k in p})
    col = {k: n for n, k in enumerate(keys)}
    positive = {p: v for p, v in pairs.items() if v > 0.0}
    rows, rhs = [], []
    for (a, b), v in positive.items():
        row = np.zeros(len(keys))
        row[col[a]] += 1.0
        row[col[b]] += 1.0
        rows.append(row)
        rhs.append(math.log(v))
    logx = np.zeros(len(keys))
    if rows:
        logx = np.linalg.lstsq(np.array(rows), np.array(rhs), rcond=None)[0]
    touched = {k for p in positive for k in p}
    values = {k: (math.exp(logx[col[k]]) if k in touched else 0.0) for k in keys}
    misses = {p: v for p, v in pairs.items()
              if abs(values[p[0]] * values[p[1]] - v) > 1e-9 * max(v, 1e-300)}
    return values, misses


def _wet_restitution(scene: Scene, mats, e_pairs):
    """A function of a pymunk arbiter at first contact: the lubricated restitution of
    :func:`drumsim.effects.drag.lubricated_restitution` at its Stokes number (closing speed of the
    bodies' centres along the normal, m* of the bodies, R* of the shapes: a segment of the wall
    is flat)."""
    import pymunk

    from ..effects.drag import lubricated_restitution, stokes_number

    mu = scene.fluid.viscosity
    nm = len(mats)
    e_dry = {}
    for (a, b), e in e_pairs.items():
        e_dry[a, b] = e_dry[b, a] = e

    def key(shape):
        c = shape.collision_type - 1
        return ("w", c - nm) if c >= nm else ("b", c)

    def wet(arbiter) -> float:
        sa, sb = arbiter.shapes
        ba, bb = sa.body, sb.body
        n = arbiter.normal  # from a to b
        dv = ba.velocity - bb.velocity
        closing = max(0.0, dv.x * n.x + dv.y * n.y)
        ra = sa.radius if isinstance(sa, pymunk.Circle) else 0.0
        rb = sb.radius if isinstance(sb, pymunk.Circle) else 0.0
        r_star = 1.0 / (1.0 / ra + 1.0 / rb) if ra and rb else (ra or rb)
        ma = ba.mass if ba.body_type == ba.DYNAMIC else math.inf
        mb = bb.mass if bb.body_type == bb.DYNAMIC else math.inf
        m_star = 1.0 / (1.0 / ma + 1.0 / mb)
        return lubricated_restitution(e_dry[key(sa), key(sb)], stokes_number(m_star, closing, r_star, mu))

    return wet


# ---------------------------------------------------------------------------------------------


class PymunkBackend(Backend):
    """Rigid balls, impulse contacts (pymunk 7 / Chipmunk2D), the chamber as one kinematic body."""

    name: ClassVar[str] = "pymunk"
    supported_effects: ClassVar[frozenset[str]] = frozenset({"gravity", "contact", "friction", "rolling", "drag",
                                                             "electrostatic", "magnetic"})
    #: no elastic_energy: contacts are rigid constraints, they store none
    provides: ClassVar[frozenset[str]] = frozenset({"chamber_work", "chamber_torque", "impacts", "checkpoint",
                                                    "effect_work", "parts"})
    options: ClassVar[dict[str, BackendOption]] = {
        "step_fraction": BackendOption(
            0.1, "automatic dt: largest travel per step at the expected top speed, in smallest radii "
                 "(smaller: later first touch detected sooner, fewer overlaps; more steps)",
            in_range(0.0, MAX_STEP_FRACTION), f"(0, {MAX_STEP_FRACTION}]"),
        "substeps": BackendOption(
            1, "pymunk steps of dt / substeps per backend step (the chamber velocity and rolling torques "
               "are set once per backend step; every sub-step's contacts are recorded)",
            whole_number(1, 1000), "whole number in [1, 1000]"),
        "iterations": BackendOption(
            10, "impulse-solver iterations per step (more: stiffer stacks, less overlap; slower)",
            whole_number(1, 10000), "whole number in [1, 10000]"),
        "sagitta_fraction": BackendOption(
            0.01, "largest sagitta of the segmented drum wall, in smallest radii (sets the segment count)",
            in_range(0.0, 0.5), "(0, 0.5]"),
        "wall_thickness": BackendOption(
            1.0, "radius of the enclosing wall's segments, in smallest ball radii (their inner face stays "
                 "on the wall); a thick wall cannot be tunnelled through",
            in_range(0.0, 10.0, lo_open=False), "[0, 10]"),
        "slop_fraction": BackendOption(
            0.05, "collision slop (overlap left uncorrected) in smallest radii",
            in_range(0.0, 0.5), "(0, 0.5]"),
        "bias_per_step": BackendOption(
            0.05, "share of the overlap beyond the slop removed per step by position correction "
                  "(capped where pymunk's collision_bias would underflow)",
            in_range(0.0, 1.0), "(0, 1]"),
        "spatial_hash": BackendOption(
            True, "use pymunk's spatial hash (cells of one mean diameter) instead of its bounding-box tree",
            lambda v: isinstance(v, bool), "True or False"),
        "solver": BackendOption(
            "auto", "'auto' (pymunk's SIMD contact solver where the CPU has one) or 'baseline'",
            lambda v: v in ("auto", "baseline"), "'auto' or 'baseline'"),
        "body_transfers": BackendOption(
            "auto", "'auto' (each step's body reads and torque writes in place in Chipmunk's body structs, "
                    "where they are verified against pymunk's getters; else pymunk.batch) or 'batch' (always "
                    "pymunk.batch); the same numbers either way (drumsim.backends.pymunk_bodies)",
            lambda v: v in ("auto", "batch"), "'auto' or 'batch'"),
        "arbiter_reads": BackendOption(
            "auto", "'auto' (each step's contacts read in place from Chipmunk's arbiter structs, where that "
                    "is verified against pymunk.batch; else pymunk.batch) or 'batch' (always pymunk.batch); "
                    "the same numbers either way (drumsim.backends.pymunk_arbiters)",
            lambda v: v in ("auto", "batch"), "'auto' or 'batch'"),
    }

    def __init__(self, scene: Scene, balls: InitialBalls, *, dt: float | None = None,
                 options: dict[str, Any] | None = None) -> None:
        super().__init__(scene, balls, dt=dt, options=options)
        import pymunk
        import pymunk.batch as batch

        self._pm = pymunk
        opt = self.option_values
        n = balls.n
        self.n = n
        self.r = balls.radii.astype(float)
        self.inertia = balls.inertias.astype(float)
        self.mat = balls.material.astype(np.int64)
        self.scene_parts = None
        if scene.parts:
            from ..parts import scene_parts_arrays

            self.scene_parts = scene_parts_arrays(scene)
        # the length steps and slop are measured in: the smallest ball (a tenth of the smallest part without balls)
        r_min = float(self.r.min()) if n else 0.1 * min(o.equal_area_radius for o in self.scene_parts.outlines)
        self._r_min = r_min
        effects = set(scene.effects)
        self._contact_on = "contact" in effects
        self._rolling_on = "rolling" in effects and self._contact_on

        # -- time step: no ball moves more than step_fraction r_min per step
        self.top_speed = expected_impact_speed(scene, balls)
        self.drag_time = drag_relaxation_time(scene, balls, self.top_speed)
        self.dt_auto = min(opt["step_fraction"] * r_min / self.top_speed, scene.frame_dt,
                           DRAG_STEP_FRACTION * self.drag_time)
        dt_limit = MAX_STEP_FRACTION * r_min / self.top_speed
        if dt is not None and dt > dt_limit:
            raise TimeStepError(
                f"dt {dt:.4g} s is above the tunnelling limit {dt_limit:.4g} s of backend 'pymunk' for this scene "
                f"(allowed: 0 < dt <= {MAX_STEP_FRACTION} r_min / v_max = {MAX_STEP_FRACTION} x {r_min:.4g} m / "
                f"{self.top_speed:.4g} m/s; pymunk has no swept collision)")
        if dt is not None and dt > MAX_DRAG_FRACTION * self.drag_time:
            raise TimeStepError(
                f"dt {dt:.4g} s is above the drag limit {MAX_DRAG_FRACTION * self.drag_time:.4g} s of backend 'pymunk' "
                f"for this scene (allowed: 0 < dt <= {MAX_DRAG_FRACTION} tau_d, tau_d = {self.drag_time:.4g} s the "
                "relaxation time of the balls' velocity under drag: explicit drag is unstable beyond 2 tau_d)")
        self._dt = float(dt) if dt is not None else self.dt_auto
        self._sub = int(opt["substeps"])
        self._h = self._dt / self._sub  # one pymunk step

        # -- space
        space = pymunk.Space()
        self.space = space
        space.iterations = int(opt["iterations"])
        space.gravity = tuple(scene.gravity) if "gravity" in effects else (0.0, 0.0)
        space.collision_slop = opt["slop_fraction"] * r_min
        # 1 - bias^h = bias_per_step; pow() underflows below ~1e-300, so cap ln(bias) at -690
        ln_bias = max(math.log1p(-min(opt["bias_per_step"], 1.0 - 1e-15)) / self._h, -690.0)
        space.collision_bias = math.exp(ln_bias)
        self.bias_per_step_used = 1.0 - math.exp(ln_bias * self._h)
        # only this step's arbiters stay cached, so a bulk read sees live contacts only
        space.collision_persistence = 1
        if opt["spatial_hash"] and n:
            space.use_spatial_hash(2.0 * float(self.r.mean()), max(1000, 10 * n))
        if opt["solver"] == "auto":
            space.solver_mode = pymunk.SolverMode.AUTO

        # -- materials -> shape values
        geom = scene_geometry(scene)
        self.geometry = geom
        mats = scene.materials
        ball_mats = sorted({int(m) for m in self.mat})
        wall_mats = sorted({int(m) for m in geom.material})
        part_mats = sorted({int(m) for m in self.scene_parts.material}) if self.scene_parts is not None else []
        friction_on = "friction" in effects
        e_pairs, mu_pairs = {}, {}
        for a in ball_mats:
            for b in ball_mats:
                if a <= b:
                    p = scene.pair(mats[a].name, mats[b].name)
                    e_pairs[("b", a), ("b", b)] = p.restitution
                    mu_pairs[("b", a), ("b", b)] = p.friction if friction_on else 0.0
            for w in wall_mats:
                p = scene.pair(mats[a].name, mats[w].name)
                e_pairs[("b", a), ("w", w)] = p.restitution
                mu_pairs[("b", a), ("w", w)] = p.friction if friction_on else 0.0
            for q in part_mats:
                p = scene.pair(mats[a].name, mats[q].name)
                e_pairs[("b", a), ("p", q)] = p.restitution
                mu_pairs[("b", a), ("p", q)] = p.friction if friction_on else 0.0
        for q in part_mats:  # parts against walls and each other
            for other in [("w", w) for w in wall_mats] + [("p", q2) for q2 in part_mats if q2 >= q]:
                p = scene.pair(mats[q].name, mats[other[1]].name)
                e_pairs[("p", q), other] = p.restitution
                mu_pairs[("p", q), other] = p.friction if friction_on else 0.0
        self.elasticity, e_miss = fit_products(e_pairs)
        self.friction, mu_miss = fit_products(mu_pairs)
        self.mu_r = np.array([[scene.pair(a.name, b.name).rolling_friction for b in mats] for a in mats]).reshape(
            len(mats), len(mats))

        def ctype(key) -> int:
            return 1 + key[1] + len(mats) * {"b": 0, "w": 1, "p": 2}[key[0]]

        self.pair_handlers: dict[str, dict[str, float]] = {}
        wet = _wet_restitution(scene, mats, e_pairs) if "drag" in effects and scene.drag.lubrication else None
        for p in sorted(set(e_miss) | set(mu_miss)):
            e_target, mu_target = e_pairs[p], mu_pairs[p]
            self.pair_handlers[f"{mats[p[0][1]].name}({p[0][0]})-{mats[p[1][1]].name}({p[1][0]})"] = {
                "restitution": e_target, "friction": mu_target}

            def pre_solve(arbiter, space_, data, e=e_target, mu=mu_target):
                arbiter.restitution = wet(arbiter) if wet is not None and arbiter.is_first_contact else e
                arbiter.friction = mu

            space.on_collision(ctype(p[0]), ctype(p[1]), pre_solve=pre_solve)
        if wet is not None:  # every other pair: the restitution of the step a contact begins in (docstring)
            def begin(arbiter, space_, data):
                arbiter.restitution = wet(arbiter)

            space.on_collision(None, None, begin=begin)

        # -- balls, then the chamber (batch records follow this order); with added mass the bodies
        # carry the inertial mass m + m_a (drumsim.effects.drag), as on the Hertz backend
        from .field_kernels import added_masses

        self.m_inertial = balls.masses.astype(float) + added_masses(scene, self.r)
        self.bodies = []
        for k in range(n):
            body = pymunk.Body(float(self.m_inertial[k]), float(balls.inertias[k]))  # I = 2/5 m r^2
            body.position = tuple(balls.positions[k])
            body.velocity = tuple(balls.velocities[k])
            body.angular_velocity = float(balls.spins[k])
            shapes = []
            if self._contact_on:
                shape = pymunk.Circle(body, float(self.r[k]))
                key = ("b", int(self.mat[k]))
                shape.elasticity, shape.friction, shape.collision_type = (
                    self.elasticity[key], self.friction[key], ctype(key))
                shapes.append(shape)
            space.add(body, *shapes)
            self.bodies.append(body)
        m = scene.motion
        self.chamber = pymunk.Body(body_type=pymunk.Body.KINEMATIC)
        off0 = m.offset(0.0)
        self.chamber.position = (float(off0[0]), float(off0[1]))
        self.chamber.angle = float(m.angle(0.0))
        self.n_wall_segments, self.sagitta, self.wall_deviation = 0, 0.0, 0.0
        shapes = self._chamber_shapes(geom, r_min, opt) if self._contact_on else []
        for shape, w in shapes:
            key = ("w", int(w))
            shape.elasticity, shape.friction, shape.collision_type = (
                self.elasticity[key], self.friction[key], ctype(key))
        space.add(self.chamber, *(s for s, _ in shapes))
        self.n_shapes_chamber = len(shapes)
        self._add_parts(pymunk, ctype)

        # -- bulk transfers and id -> index (0..N-1 balls, N the chamber)
        ids = np.array([b.id for b in self.bodies] + [self.chamber.id] + [b.id for b in self._part_bodies_in_order],
                       dtype=np.uint64)
        B, A = batch.BodyFields, batch.ArbiterFields
        check = batch.Buffer()
        batch.get_space_bodies(space, B.BODY_ID, check)
        if not np.array_equal(np.frombuffer(check.int_buf(), dtype=np.uint64), ids):
            raise RuntimeError("pymunk body iteration order is not insertion order; the adapter relies on it")
        self.transfers = body_transfers(space, self.bodies + [self.chamber] + self._part_bodies_in_order,
                                        allow_direct=opt["body_transfers"] == "auto" and self._contact_on)
        frame_fields = ("angle", "position", "velocity", "angular_velocity")
        self._read_all = self.transfers.reader(frame_fields)
        self._frame_cols = tuple(self.transfers.columns(frame_fields)[1][k] for k in frame_fields)
        self._read_spins = self.transfers.reader(("velocity", "angular_velocity"))
        self._kern = None
        self.arbiters = None  # a pymunk_arbiters reader, with contact
        if self._contact_on:
            from . import pymunk_kernels
            from .compiled import segment_bounds
            from .pymunk_arbiters import arbiter_reads

            self._kern = pymunk_kernels.after_step
            # at most half full: every arbiter looks two bodies up, and pymunk's step has evicted the
            # table from cache by then (at N = 8000 the kernel took 8.4 % of a step at a quarter full,
            # 6.0 % at half: bench_backends.py --breakdown)
            size = 1 << max(4, int(2 * len(ids) - 1).bit_length())
            self._id_table = np.zeros((size, 2), np.uint64)
            pymunk_kernels.build_table(ids, self._id_table)
            # per step: the bodies' state for the momentum balance; of the arbiters, the bodies,
            # the first-contact flag and the normal (which surface), and the impulse only for rolling
            state_fields = ("position", "velocity", "angular_velocity") + (
                ("angle",) if self.scene_parts is not None else ())
            self._read_state = self.transfers.reader(state_fields)
            cols = self.transfers.columns(state_fields)[1]
            self._angle_col = cols["angle"] if self.scene_parts is not None else 0
            self._scols = (cols["position"], cols["velocity"], cols["angular_velocity"])
            arb_fields = A.BODY_A_ID | A.BODY_B_ID | A.IS_FIRST_CONTACT | A.NORMAL
            if self._rolling_on or self.scene_parts is not None:
                arb_fields |= A.TOTAL_IMPULSE
            if self.scene_parts is not None:
                arb_fields |= A.CONTACT_COUNT | A.POINT_A_1 | A.POINT_B_1 | A.POINT_A_2 | A.POINT_B_2
            self.arbiters = arbiter_reads(space, self.bodies + [self.chamber] + self._part_bodies_in_order, arb_fields,
                                          allow_direct=opt["arbiter_reads"] == "auto")
            col = self.arbiters.column
            self._acols = (col("BODY_A_ID"), col("BODY_B_ID"), col("IS_FIRST_CONTACT"), col("NORMAL"),
                           col("TOTAL_IMPULSE") if (self._rolling_on or self.scene_parts is not None) else 0)
            if self.scene_parts is not None:
                self._pcols = tuple(col(f) for f in ("CONTACT_COUNT", "POINT_A_1", "POINT_B_1", "POINT_A_2",
                                                     "POINT_B_2"))
            gx, gy = space.gravity
            self._kern_balls = (self.m_inertial, self.inertia, self.r, self.mat, float(gx), float(gy))
            seg = np.ascontiguousarray(geom.segments, dtype=float).reshape(-1, 4)
            self._kern_geometry = (seg, segment_bounds(seg), np.ascontiguousarray(geom.concave, dtype=float),
                                   np.ascontiguousarray(geom.convex, dtype=float), geom.material.astype(np.int64),
                                   geom.surface_class.astype(np.int64), self.mu_r)
            self._chamber_id = np.uint64(self.chamber.id)
            # the kernel's work arrays, reused from step to step (grown when the arbiters outnumber them)
            self._new_scratch = pymunk_kernels.new_scratch
            self._scratch = self._new_scratch(max(1024, 4 * n), len(ids), n)
        self._torque = np.zeros(len(ids))  # [N m], rolling torques for the next step (0 for the chamber)
        self._write_torque = self.transfers.writer("torque", self._torque)
        self._vel_prev = self._read_velocities()
        self._translating = scene.motion.translates  # vibration or revolution
        self._imp = np.zeros((max(1024, 4 * n), 7))
        self._imp_n = np.zeros(1, np.int64)
        self._ch = (float(off0[0]), float(off0[1]), float(m.angle(0.0)), 0.0, 0.0, 0.0)

        self.ignored = self._ignored_stiffness(scene, balls)
        if self.ignored:
            import warnings

            warnings.warn(self.ignored, stacklevel=3)

        self._time = 0.0
        self._steps = 0
        self._clock = 0  # steps since t = 0 (negative while settling)
        self._work = 0.0
        self._ang_impulse = 0.0
        self._pose_cache: tuple[int, np.ndarray] | None = None
        self._fields = _FieldForces(self, geom) if any(e in effects for e in ("drag", "electrostatic", "magnetic")) \
            else None
        self._cost = np.zeros(6)  # CPU s of drag, electrostatic, magnetic, the pymunk step + its kernel, steps; count
        self._pymunk_steps = 0

    # -- rigid parts (drumsim.parts; kernel in pymunk_parts) -------------------------------------

    def _add_parts(self, pymunk, ctype) -> None:
        """A body per part after the chamber: free parts dynamic (their mass and inertia from the
        outline, not pymunk's), then fixed ones kinematic, moved with the chamber."""
        self._part_bodies: list = []  # scene order
        self._part_bodies_in_order: list = []  # body order: free, then fixed
        sp = self.scene_parts
        if sp is None:
            return
        order = [p for p in range(sp.n) if sp.free[p]] + [p for p in range(sp.n) if not sp.free[p]]
        self._part_row = np.zeros(sp.n, np.int64)
        bodies = {}
        for rank, p in enumerate(order):
            if sp.free[p]:
                body = pymunk.Body(float(sp.mass[p]), float(sp.inertia[p]))
                body.velocity, body.angular_velocity = tuple(sp.velocity[p]), float(sp.spin[p])
            else:
                body = pymunk.Body(body_type=pymunk.Body.KINEMATIC)
            body.position, body.angle = tuple(sp.position[p]), float(sp.angle[p])
            o = sp.outlines[p]
            if o.round:
                shape = pymunk.Circle(body, o.rho)
            else:
                shape = pymunk.Poly(body, [tuple(v) for v in o.inner], radius=o.rho)
            key = ("p", int(sp.material[p]))
            shape.elasticity, shape.friction, shape.collision_type = (
                self.elasticity[key], self.friction[key], ctype(key))
            shapes = [shape] if self._contact_on else []
            self.space.add(body, *shapes)
            bodies[p] = body
            self._part_row[p] = self.n + 1 + rank
        self._part_bodies = [bodies[p] for p in range(sp.n)]
        self._part_bodies_in_order = [bodies[p] for p in order]
        self._n_free = int(sp.free.sum())
        self._prows = np.zeros((1024, 11))
        self._prows_n = np.zeros(1, np.int64)
        self._pcells = np.zeros((3, sp.n_cells, 2))

    def _part_log(self):
        from .part_kernels import Log

        return Log(self._pcells, self._prows, self._prows_n, self.geometry.n_surfaces, np.zeros(1))

    def _part_arbiters(self, ai, af, state, h: float, t: float):
        """The arbiters that touch no part, after reducing those that do (pymunk_parts)."""
        from .pymunk_parts import part_arbiters

        sp = self.scene_parts
        if len(self._prows) - self._prows_n[0] < 2 * len(ai):
            self._prows = np.concatenate([self._prows, np.zeros((len(self._prows) + 2 * len(ai), 11))])
        m, inertia, radii, mat, gx, gy = self._kern_balls
        seg, bounds, conc, conv, _, _, mu_r = self._kern_geometry
        keep, work, ang = part_arbiters(
            ai, af, self._acols, self._pcols, self._id_table, self._chamber_id, state, self._scols, self._angle_col,
            self._vel_prev, self.n, m, inertia, radii, mat, self._ch, h, t, self._rolling_on, mu_r, sp.inner, sp.start,
            sp.rho, self._part_row, sp.free, sp.mass, sp.inertia, sp.material, sp.feature_start, sp.cell0, sp.ncell,
            sp.feature_s0, sp.feature_length, seg, bounds, conc, conv, gx, gy, self._n_free, self._imp, self._imp_n,
            self._part_log(), self._torque)
        self._work += work
        self._ang_impulse += ang
        return ai[keep], af[keep]

    def _place_fixed_parts(self, k: int, dt: float | None) -> None:
        """Fixed parts at the chamber's analytic pose of step k: with ``dt``, by secant velocities
        over the coming step (as the chamber); without, put there at rest."""
        sp = self.scene_parts
        if sp is None:
            return
        th, x, y = self._pose(k)
        c, s = math.cos(th), math.sin(th)
        for p in np.flatnonzero(~sp.free):
            bx, by, a = sp.place[p]
            target = (x + c * bx - s * by, y + s * bx + c * by)
            body = self._part_bodies[p]
            if dt is None:
                body.position, body.angle = target, th + a
                body.velocity, body.angular_velocity = (0.0, 0.0), 0.0
            else:
                pos = body.position
                body.velocity = ((target[0] - pos.x) / dt, (target[1] - pos.y) / dt)
                body.angular_velocity = (th + a - body.angle) / dt

    def raw_space(self):
        """A fresh pymunk space with this run's settings (iterations, gravity, slop, bias,
        persistence, spatial hash, solver), the balls as they are now and the chamber's shapes at
        its pose, and nothing of the adapter (no torques, no reads, no handlers, no parts): what raw
        pymunk steps in ``comparisons/bench_backends.py`` and in the tests that compare with it."""
        pm, src = self._pm, self.space
        space = pm.Space()
        space.iterations, space.gravity = src.iterations, src.gravity
        space.collision_slop, space.collision_bias = src.collision_slop, src.collision_bias
        space.collision_persistence = src.collision_persistence
        if self.option_values["spatial_hash"] and self.n:
            space.use_spatial_hash(2.0 * float(self.r.mean()), max(1000, 10 * self.n))
        space.solver_mode = src.solver_mode
        for b in self.bodies:
            body = pm.Body(b.mass, b.moment)
            body.position, body.velocity, body.angular_velocity = b.position, b.velocity, b.angular_velocity
            shapes = []
            for s in b.shapes:
                c = pm.Circle(body, s.radius)
                c.elasticity, c.friction = s.elasticity, s.friction
                shapes.append(c)
            space.add(body, *shapes)
        chamber = pm.Body(body_type=pm.Body.KINEMATIC)
        chamber.position, chamber.angle = self.chamber.position, self.chamber.angle
        walls = []
        for s in self.chamber.shapes:
            w = pm.Segment(chamber, s.a, s.b, s.radius) if isinstance(s, pm.Segment) else \
                pm.Circle(chamber, s.radius, s.offset)
            w.elasticity, w.friction = s.elasticity, s.friction
            walls.append(w)
        space.add(chamber, *walls)
        return space

    def take_part_contacts(self):
        from ..result import PartContacts

        if self.scene_parts is None:
            return PartContacts.empty(), np.zeros((3, 0, 2))
        k = int(self._prows_n[0])
        rows = self._prows[:k]
        rows = rows[np.lexsort((rows[:, 9], rows[:, 4], rows[:, 2], rows[:, 1], rows[:, 0]))]
        self._prows_n[0] = 0
        cells = self._pcells.copy()
        self._pcells[:] = 0.0
        return PartContacts.from_rows(rows), cells

    def _part_frame(self, rec: np.ndarray, cols) -> PartFrame | None:
        """The parts from the bulk body read ``rec`` (all bodies), columns (angle, position, velocity, spin)."""
        if self.scene_parts is None:
            return None
        o_a, o_p, o_v, o_w = cols
        r = rec[self._part_row]
        return PartFrame(r[:, o_p:o_p + 2].copy(), r[:, o_a].copy(), r[:, o_v:o_v + 2].copy(), r[:, o_w].copy())

    def _ignored_stiffness(self, scene: Scene, balls: InitialBalls) -> str:
        """A sentence if a scene property this backend ignores (the contact stiffness) would matter:
        Hertz's overlap at the expected impact speed above STIFFNESS_MATTERS of the radius."""
        from ..effects.contact import (effective_mass, effective_radius, hertz_contact_time, hertz_max_overlap,
                                       hertz_stiffness)

        if not self._contact_on or not balls.n:
            return ""
        mats, v = scene.materials, self.top_speed
        worst = (0.0, "", 0.0, 0.0)
        wall_mats = {int(m) for m in self.geometry.material}
        for k in {int(balls.material[i]) for i in range(balls.n)}:
            i = int(np.argmin(np.where(balls.material == k, balls.radii, np.inf)))
            r, m = float(balls.radii[i]), float(balls.masses[i])
            cases = [(mats[k].name, effective_mass(m, m), effective_radius(r, 1.0 / r), 2.0 * v, k)]
            cases += [(mats[w].name, m, r, v, w) for w in wall_mats]
            for other, m_star, r_star, speed, w in cases:
                e_star = scene.pair(mats[k].name, mats[w].name).effective_modulus
                if not math.isfinite(e_star):
                    continue
                ratio = hertz_max_overlap(m_star, hertz_stiffness(e_star, r_star), speed) / r
                if ratio > worst[0]:
                    worst = (ratio, f"'{mats[k].name}' balls against '{other}'", e_star,
                             hertz_contact_time(m_star, r_star, e_star, speed))
        if worst[0] <= STIFFNESS_MATTERS:
            return ""
        return (f"backend 'pymunk' ignores the contacts' stiffness (youngs_modulus: its contacts are rigid), "
                f"but in this scene it matters: Hertz gives {worst[1]} overlaps of {worst[0]:.0%} of the radius "
                f"(E* = {worst[2]:.3g} Pa) and contacts of {worst[3]:.3g} s at the expected {v:.3g} m/s; results "
                "here do not change with the stiffness as they should: use backend='hertz'")

    # -- chamber shapes ----------------------------------------------------------------------

    def _chamber_shapes(self, geom, r_min: float, opt: dict[str, Any]) -> list:
        """pymunk shapes of the chamber (each with its material index), body frame."""
        pm = self._pm
        body = self.chamber
        thick = opt["wall_thickness"] * r_min
        out = []
        ch = self.scene.chamber
        n_poly = len(geom.polygon)
        if ch.shape == "circle":
            # A regular n-gon whose inradius a and circumradius a / cos(pi/n) straddle R:
            # (a + a / cos) / 2 = R, so the wall is within +-s/2 of the circle, s = a (1/cos - 1).
            R = float(geom.concave[0, 2])
            frac = opt["sagitta_fraction"]
            n_seg = 8
            while True:
                cs = math.cos(math.pi / n_seg)
                a = 2.0 * R * cs / (1.0 + cs)
                if a * (1.0 / cs - 1.0) <= frac * r_min:
                    break
                n_seg += 1
            self.n_wall_segments, self.sagitta = n_seg, a * (1.0 / cs - 1.0)
            self.wall_deviation = 0.5 * self.sagitta
            out += self._ring(n_seg, (a + thick) / cs, 0.0, thick, int(geom.material[len(geom.segments)]))
        elif ch.shape == "polygon":
            # the sides' lines pushed out by the thickness: inner faces on the sides, corners exact
            cs = math.cos(math.pi / n_poly)
            v = geom.polygon
            angle0 = math.atan2(v[0, 1], v[0, 0])
            r_in = float(np.hypot(*v[0])) * cs
            self.n_wall_segments = n_poly
            out += self._ring(n_poly, (r_in + thick) / cs, angle0, thick, int(geom.material[0]))
        for k in range(n_poly, len(geom.segments)):  # lifters, explicit walls: zero thickness
            ax, ay, bx, by = geom.segments[k]
            out.append((pm.Segment(body, (ax, ay), (bx, by), 0.0), int(geom.material[k])))
        base = len(geom.segments) + len(geom.concave)
        for k, (cx, cy, ro) in enumerate(geom.convex):
            out.append((pm.Circle(body, float(ro), (float(cx), float(cy))), int(geom.material[base + k])))
        return out

    def _ring(self, n: int, circumradius: float, angle0: float, thick: float, material: int) -> list:
        t = angle0 + 2.0 * math.pi * np.arange(n + 1) / n
        p = circumradius * np.stack([np.cos(t), np.sin(t)], axis=1)
        return [(self._pm.Segment(self.chamber, tuple(p[k]), tuple(p[k + 1]), thick), material) for k in range(n)]

    # -- Backend interface ------------------------------------------------------------------

    @property
    def dt(self) -> float:
        return self._dt

    @property
    def time(self) -> float:
        return self._time

    @property
    def steps(self) -> int:
        return self._steps

    def settle(self, duration: float) -> None:
        if duration > 0:
            self._hold_chamber(0)
            for _ in range(int(math.ceil(duration / self._dt - 1e-9))):
                self._step(0.0)
        self._time, self._steps, self._clock = 0.0, 0, 0
        self._work, self._ang_impulse = 0.0, 0.0
        self._imp_n[0] = 0
        self._cost[:] = 0.0
        if self._fields is not None:
            self._fields.work = 0.0
        for body in self.bodies:  # ball angles count from t = 0
            body.angle = 0.0
        if self.scene_parts is not None:
            self._prows_n[0] = 0
            self._pcells[:] = 0.0

    def advance(self, t_end: float) -> None:
        target = int(math.ceil(t_end / self._dt - 1e-9))
        moving = not self.scene.motion.is_static
        if not moving and self._clock < target:
            self._hold_chamber(0)
        while self._clock < target:
            if moving:
                self._set_chamber_velocity(self._clock + 1)
            self._step((self._clock + 1) * self._dt)
            self._clock += 1
            self._steps += 1
            self._time = self._clock * self._dt

    def frame(self) -> Frame:
        every = self._read_all()
        rec = every[: self.n]
        o_a, o_p, o_v, o_w = self._frame_cols
        m, t = self.scene.motion, self._time
        return Frame(
            time=t, positions=rec[:, o_p:o_p + 2].copy(), velocities=rec[:, o_v:o_v + 2].copy(),
            angles=rec[:, o_a].copy(), spins=rec[:, o_w].copy(),
            chamber_angle=float(m.angle(t)), chamber_offset=np.asarray(m.offset(t), dtype=float).copy(),
            chamber_angular_velocity=float(m.angular_velocity(t)),
            chamber_velocity=np.asarray(m.velocity(t), dtype=float).copy(),
            chamber_work=self._work, chamber_angular_impulse=self._ang_impulse,
            effect_work=self._fields.work if self._fields is not None else math.nan,
            parts=self._part_frame(every, (o_a, o_p, o_v, o_w)))

    def time_step_bounds(self) -> tuple[dict[str, float], float]:
        """The steps [s] each bound allows (the automatic dt is the smallest) and the top speed [m/s]
        the travel bound was taken at (:func:`drumsim.plan`)."""
        r_min = self._r_min
        frac = self.option_values["step_fraction"]
        return ({f"travel per step: {frac:g} r_min at {self.top_speed:.3g} m/s": frac * r_min / self.top_speed,
                 "frame interval": self.scene.frame_dt}, self.top_speed)

    def take_impacts(self) -> Impacts:
        k = int(self._imp_n[0])
        rows = self._imp[:k]
        rows = rows[np.lexsort((rows[:, 5], rows[:, 2], rows[:, 3], rows[:, 1], rows[:, 0]))]  # see pymunk_kernels: Order
        self._imp_n[0] = 0
        return Impacts(time=rows[:, 0].copy(), i=rows[:, 1].astype(np.int64), j=rows[:, 2].astype(np.int64),
                       kind=rows[:, 3].astype(np.int64), normal_speed=rows[:, 4].copy(),
                       position=rows[:, 5:7].copy())

    def meta(self) -> dict[str, Any]:
        sp = self.space
        return {
            "options": dict(self.option_values),
            "effects": list(self.scene.effects),
            "contact_model": "rigid impulse contacts (Chipmunk2D sequential impulses): restitution as a "
                             "velocity target, Coulomb friction; rolling: constant directional torque "
                             "(drumsim.effects.rolling) with F_n = impulse / dt of the previous step",
            "integrator": "pymunk (semi-implicit Euler: positions with the old velocity, then velocities)",
            "chamber_work": "from the balls' momentum balance over each pymunk step (pymunk_kernels), wall "
                            "rolling couples included",
            "pymunk_version": self._pm.version,
            "body_transfers": "in place (verified cpBody layout)" if self.transfers.direct else "pymunk.batch",
            "arbiter_reads": None if self.arbiters is None else
            "in place (verified cpArbiter reads)" if self.arbiters.direct else
            "pymunk.batch" + (f" ({self.arbiters.reason})" if self.arbiters.reason else ""),
            "dt_auto": self.dt_auto,
            "top_speed": self.top_speed,
            "dt_limit": MAX_STEP_FRACTION * self._r_min / self.top_speed,
            "pymunk_dt": self._h,
            "substeps": self._sub,
            "iterations": sp.iterations,
            "collision_slop": sp.collision_slop,
            "collision_bias": sp.collision_bias,
            "bias_per_step": self.bias_per_step_used,
            "collision_persistence": sp.collision_persistence,
            "spatial_hash": bool(self.option_values["spatial_hash"]),
            "spatial_hash_cell": 2.0 * float(self.r.mean()) if self.n else 0.0,
            "solver": self.option_values["solver"],
            "wall_segments": self.n_wall_segments,
            "wall_sagitta": self.sagitta,
            "wall_sagitta_over_r_min": self.sagitta / self._r_min if self.n else 0.0,
            "wall_deviation": self.wall_deviation,
            "wall_thickness": self.option_values["wall_thickness"] * self._r_min,
            "chamber_shapes": self.n_shapes_chamber,
            "ball_inertia": "2/5 m r^2 (sphere)",
            "shape_elasticity": {f"{self.scene.materials[k[1]].name}({k[0]})": v for k, v in self.elasticity.items()},
            "shape_friction": {f"{self.scene.materials[k[1]].name}({k[0]})": v for k, v in self.friction.items()},
            "pair_handlers": self.pair_handlers,
            **self._cost_meta(),
            **(self._fields.fk.terms_meta(self.scene, self.balls, *self._fields.terms) if self._fields is not None
               else {}),
            "ignored": self.ignored or None,
        }

    def _cost_meta(self) -> dict[str, Any]:
        """The effects the step evaluated and the share of its CPU time each took (every
        TIMING_STRIDE-th pymunk step timed)."""
        ran = [e for e in self.scene.effects if e in self.supported_effects]
        c = self._cost
        out: dict[str, Any] = {"effects_ran": ran, "effect_cost_steps": int(c[5])}
        if c[4] <= 0.0:
            return out
        share = {name: float(c[slot] / c[4]) for slot, name in enumerate(("drag", "electrostatic", "magnetic"))
                 if name in ran}
        share["contact"] = float(c[3] / c[4])
        share["other"] = max(0.0, 1.0 - sum(share.values()))
        out["effect_cost"] = share
        out["effect_cost_note"] = ("share of the CPU time of a step (every %d-th pymunk step timed): contact is "
                                   "pymunk's step and the adapter's kernel (gravity, contact, friction, rolling); "
                                   "other: the adapter's remaining Python" % TIMING_STRIDE)
        return out

    def health_advice(self, breach) -> str:
        """What would help this backend past a health breach (:mod:`drumsim.health`)."""
        opt = self.option_values
        step = (f"a smaller step: option step_fraction {opt['step_fraction']:g} -> {0.5 * opt['step_fraction']:g} "
                f"(dt {self._dt:.3g} s), or substeps = {2 * opt['substeps']}")
        if breach.kind == "energy":
            return (f"more solver iterations: option iterations {opt['iterations']} -> {4 * opt['iterations']} (the "
                    f"impulse solver stops short of converging in stacks and makes energy), or {step}")
        if breach.kind == "containment":
            return f"{step}, or a thicker wall: wall_thickness {opt['wall_thickness']:g} -> {2 * opt['wall_thickness']:g}"
        if breach.kind == "overlap":
            return f"{step}, or more iterations ({opt['iterations']} -> {4 * opt['iterations']})"
        return f"{step}; if the scene's masses or speeds are extreme, check them"

    def state(self) -> dict[str, np.ndarray]:
        """Ball and chamber state and counters. pymunk's cached contacts (the solver's warm-start
        impulses) are not in its public API and are not kept, so a resumed run takes its first
        steps without warm start and agrees with an uninterrupted one to the solver's tolerance,
        then diverges as any granular flow does (the closing note of issue 17 measures it; pymunk's
        own Space.copy() also diverges from its original from the second step)."""
        f = self.frame()
        return {
            "positions": f.positions, "velocities": f.velocities, "angles": f.angles, "spins": f.spins,
            "chamber": np.array([self.chamber.position.x, self.chamber.position.y, self.chamber.angle]),
            "torque": self._torque.copy(),
            "clock": np.array([self._time, float(self._steps), float(self._clock), self._work, self._ang_impulse]),
            **({"charges": self._fields.elec.q.copy()} if self._fields is not None and self._fields.elec is not None
               else {}),
            **({"effect_work": np.array([self._fields.work])} if self._fields is not None else {}),
            **({} if self.scene_parts is None else {"parts": np.array(
                [[*b.position, b.angle, *b.velocity, b.angular_velocity] for b in self._part_bodies])}),
        }

    def restore(self, state: dict[str, np.ndarray]) -> None:
        n = self.n
        expect = {"positions": (n, 2), "velocities": (n, 2), "angles": (n,), "spins": (n,), "chamber": (3,),
                  "torque": (n + 1,), "clock": (5,)}
        for key, shape in expect.items():
            if key not in state or np.shape(state[key]) != shape:
                raise BackendError(f"backend 'pymunk': the state's {key} has shape "
                                   f"{np.shape(state[key]) if key in state else 'none'}, this scene needs {shape} "
                                   f"({n} balls): it is another scene's state")
        for k, body in enumerate(self.bodies):
            body.position = tuple(state["positions"][k])
            body.velocity = tuple(state["velocities"][k])
            body.angle = float(state["angles"][k])
            body.angular_velocity = float(state["spins"][k])
        cx, cy, th = state["chamber"]
        self.chamber.position, self.chamber.angle = (float(cx), float(cy)), float(th)
        self._torque[:] = state["torque"]
        t, steps, clock, work, ang = state["clock"]
        self._time, self._steps, self._clock = float(t), int(steps), int(clock)
        self._work, self._ang_impulse = float(work), float(ang)
        for body, (x, y, a, vx, vy, w) in zip(self._part_bodies, state.get("parts", ())):
            body.position, body.angle, body.velocity, body.angular_velocity = (x, y), a, (vx, vy), w
        self._vel_prev = self._read_velocities()
        if self._fields is not None:
            if "charges" in state and self._fields.elec is not None:
                self._fields.elec.q[:] = state["charges"]  # in place: the electrostatic term holds it
            self._fields.work = float(state["effect_work"][0]) if "effect_work" in state else 0.0

    # -- stepping ----------------------------------------------------------------------------

    def _pose(self, k: int) -> tuple[float, float, float]:
        """Analytic chamber angle and offset at step index k (t = k dt), evaluated in chunks."""
        chunk = 4096
        if self._pose_cache is None or not (self._pose_cache[0] <= k < self._pose_cache[0] + chunk):
            start = k
            t = (start + np.arange(chunk)) * self._dt
            m = self.scene.motion
            off = m.offset(t)
            self._pose_cache = (start, np.stack([m.angle(t) + 0.0 * t, off[:, 0], off[:, 1]], axis=1))
        row = self._pose_cache[1][k - self._pose_cache[0]]
        return float(row[0]), float(row[1]), float(row[2])

    def _set_chamber_velocity(self, k_next: int) -> None:
        """Secant velocities that take the chamber body to the analytic pose of step k_next."""
        th1, x1, y1 = self._pose(k_next)
        body, dt = self.chamber, self._dt
        om = (th1 - body.angle) / dt
        body.angular_velocity = om
        vx = vy = 0.0
        if self._translating:
            p = body.position
            vx, vy = (x1 - p.x) / dt, (y1 - p.y) / dt
            body.velocity = (vx, vy)
        self._ch = (x1, y1, th1, vx, vy, om)
        self._place_fixed_parts(k_next, dt)

    def _hold_chamber(self, k: int) -> None:
        """Chamber at rest at the analytic pose of step k (settling; a static scene)."""
        th, x, y = self._pose(k)
        body = self.chamber
        body.position, body.angle = (x, y), th
        body.velocity, body.angular_velocity = (0.0, 0.0), 0.0
        self._ch = (x, y, th, 0.0, 0.0, 0.0)
        self._place_fixed_parts(k, None)

    def _read_velocities(self) -> np.ndarray:
        """(N + 1, 3) vx, vy, spin of the balls and the chamber."""
        return self._read_spins().reshape(-1, 3).copy()

    def _step(self, t_end: float) -> None:
        """One backend step: `substeps` pymunk steps, each reduced by the kernel. Written flat:
        its Python runs once per pymunk step."""
        space, h, sub_n = self.space, self._h, self._sub
        kern, rolling, fields = self._kern, self._rolling_on, self._fields
        read_arbiters = self.arbiters.read if kern is not None else None
        for sub in range(sub_n):
            self._pymunk_steps += 1
            timed = self._pymunk_steps % TIMING_STRIDE == 0  # for meta['effect_cost']
            c0 = time.process_time() if timed else 0.0
            if rolling:
                self._write_torque()
            if fields is not None:  # the drag, electrostatic and magnetic forces of this step
                fields.before(t_end - (sub_n - 1 - sub) * h, h, self._cost if timed else None)
            c1 = time.process_time() if timed else 0.0
            first_row = int(self._imp_n[0])
            space.step(h)
            if kern is None:
                self._after_step(timed, c0, c1, h, first_row)
                continue
            state = self._read_state()
            ai, af = read_arbiters()
            if len(self._imp) - self._imp_n[0] < len(ai):
                self._imp = np.concatenate([self._imp, np.zeros((len(self._imp) + len(ai), 7))])
            if len(ai) > len(self._scratch[2]):
                self._scratch = self._new_scratch(2 * len(ai), len(self._torque), self.n)
            if self.scene_parts is not None:
                ai, af = self._part_arbiters(ai, af, state, h, t_end - (sub_n - 1 - sub) * h)
            work, ang = kern(ai, af, self._acols, self._id_table, self._chamber_id, state, self._scols,
                             self._vel_prev, *self._kern_balls, self._ch, *self._kern_geometry, rolling, h,
                             t_end - (sub_n - 1 - sub) * h, self._torque, self._imp, self._imp_n, self._scratch)
            self._work += work
            self._ang_impulse += ang
            self._after_step(timed, c0, c1, h, first_row)

    def _after_step(self, timed: bool, c0: float, c1: float, h: float, first_row: int) -> None:
        """The fields' work and contact charging after a pymunk step; the step's CPU time if timed."""
        c2 = time.process_time() if timed else 0.0
        if self._fields is not None:
            self._fields.after(h, first_row)
        if timed:
            self._cost[3] += c2 - c1
            self._cost[4] += time.process_time() - c0
            self._cost[5] += 1


#: every 64th step is timed for the shares of step time in ``meta['effect_cost']``
TIMING_STRIDE = 64


class _FieldForces:
    """The drag, electrostatic and magnetic forces of a pymunk run, through the Hertz backend's
    compiled terms (:mod:`drumsim.backends.field_kernels`; module docstring, step 2), and their
    work on the balls."""

    def __init__(self, backend: PymunkBackend, geom) -> None:
        from ..effects.drag import chamber_acceleration
        from . import field_kernels as fk
        from .hertz_kernels import Balls, Pose

        self.backend, self.fk, self.Pose, self.chamber_acceleration = backend, fk, Pose, chamber_acceleration
        sc, n = backend.scene, backend.n
        gx, gy = backend.space.gravity
        self.g = (float(gx), float(gy))
        self.terms = fk.build_terms(sc, backend.balls, self.g, geom)
        self.drag, self.elec, self.magn = self.terms
        z2 = np.zeros((n, 2))
        self.balls = Balls(z2.copy(), z2.copy(), np.zeros(n), np.zeros(n), z2.copy(), np.zeros(n), backend.r,
                           backend.m_inertial, backend.inertia, backend.mat)
        self.m_a = fk.added_masses(sc, backend.r)
        self.moving = self.drag is not None and self.drag.moving
        self.rotational = self.drag is not None and self.drag.rotational
        self.n = n
        self.work = 0.0
        self.before_v = np.zeros((n, 3))
        self.nb = len(backend._torque)  # every body: the balls, the chamber, rigid parts
        self.forces = np.zeros((self.nb, 2))
        self.torques = np.zeros(self.nb)
        tr, names = backend.transfers, ("position", "velocity", "angular_velocity")
        self._read = tr.reader(names)
        self.cols = tuple(tr.columns(names)[1][k] for k in names)
        self._write_force, self._write_torque = tr.writer("force", self.forces), tr.writer("torque", self.torques)
        self.pose = None

    def _state(self) -> np.ndarray:
        return self._read()[: self.n]

    def before(self, t: float, h: float, cost: np.ndarray | None) -> None:
        """Forces for the step of length h [s] ending at t [s] set on the bodies."""
        b, fk, balls = self.backend, self.fk, self.balls
        st = self._state()
        op, ov, ow = self.cols
        balls.v[:] = st[:, ov:ov + 2]
        balls.w[:] = st[:, ow]
        balls.x[:] = st[:, op:op + 2] + h * balls.v  # where the step moves them before it applies forces
        self.before_v[:, :2], self.before_v[:, 2] = balls.v, balls.w
        cx, cy, th, vx, vy, om = b._ch
        al = ax = ay = 0.0
        if self.moving:
            a = self.chamber_acceleration(b.scene.motion, np.array([t]))
            al, ax, ay = float(a[0][0]), float(a[1][0]), float(a[2][0])
        pose = self.pose = self.Pose(math.cos(th), math.sin(th), cx, cy, om, vx, vy, al, ax, ay)
        balls.acc[:] = 0.0
        balls.alpha[:] = 0.0
        for slot, term, call in ((0, self.drag, lambda: fk.drag_forces(balls, balls.v, balls.w, pose, self.drag, 0.0)),
                                 (1, self.elec, lambda: fk.electric_forces(balls, balls.v, pose, self.elec, 0.0)),
                                 (2, self.magn, lambda: fk.magnetic_forces(t, balls, balls.v, pose, self.magn, 0.0))):
            if term is not None:
                c = time.process_time() if cost is not None else 0.0
                call()
                if cost is not None:
                    cost[slot] += time.process_time() - c
        self.forces[: self.n] = balls.acc
        self._write_force()
        if self.rotational:
            self.torques[:] = b._torque
            self.torques[: self.n] += balls.alpha
            self._write_torque()
        if b._kern is not None:  # the chamber's momentum balance (pymunk_kernels) must not count them as its own
            b._vel_prev[: self.n, :2] += h * balls.acc / b.m_inertial[:, None]
            b._vel_prev[: self.n, 2] += h * balls.alpha / b.inertia

    def after(self, h: float, first_row: int) -> None:
        """The step's work of the forces on the balls (with the step's mean velocities, so that
        it is the kinetic energy they gave), and the charge the contacts begun in it exchanged."""
        st = self._state()
        _, ov, ow = self.cols
        self.work += self.fk.step_work(self.balls.acc, self.balls.alpha, self.before_v, st[:, ov:ov + 2], st[:, ow],
                                       self.m_a, self.g[0], self.g[1], h)
        el = self.elec
        if el is not None and el.charging:
            b = self.backend
            self.fk.charge_contacts(b._imp, first_row, int(b._imp_n[0]), self.balls, self.pose, el)
