"""Rigid parts: the outline in the part's own frame, its mass properties, and the cells of its perimeter.

A part's outline is a rounded convex polygon: the Minkowski sum of an *inner* convex polygon
(counter-clockwise vertices, n >= 3) and a disc of the edge radius rho. Its sides are flat (the
inner sides pushed out by rho), its corners circular arcs of radius rho about the inner vertices
(rho = 0: sharp, vertices). A round part of radius R is the one-vertex case: inner = [[0, 0]],
rho = R. That is also pymunk's ``Poly(vertices, radius=rho)`` exactly. Distances to it are
:func:`drumsim.geometry.rounded_polygon_distance` (one implementation, compiled for the kernels).

The nominal outline the user gives (a rectangle of width x height, a polygon) is the outer one: an
edge radius rounds the corners *inside* it, as deburring does, so the inner polygon is the nominal
one with every side moved in by rho.

Perimeter: arc length s runs counter-clockwise from the start of face 0: face 0 (inner vertex 0 to
1), corner 1, face 1, corner 2, ..., face n-1, corner 0. Finishing intensity is kept in *cells*
along it (:meth:`PartOutline.cells`): ``FACE_CELLS`` per side, ``CORNER_CELLS`` per rounded
corner, one per sharp corner (an edge of radius 0 has no length: its intensity is per edge, not
per metre), ``ROUND_CELLS`` round a round part (all face: it has no edges).

Mass: the outline extruded by the part's thickness t along the drum axis (see
:class:`drumsim.scene.Part`): m = rho_m A t, I = rho_m t J, with A and J (the polar second moment
about the centroid) exact for the rounded polygon: inner polygon + a rectangle on each side + a
circular sector at each corner.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from functools import lru_cache
from typing import TYPE_CHECKING

import numpy as np

from .errors import SceneError

if TYPE_CHECKING:
    from .scene import Part

FACE_CELLS = 24
CORNER_CELLS = 6
ROUND_CELLS = 72
#: A sharp corner (edge radius 0) is a vertex for the geometry; for the *stiffness* of its Hertz
#: contacts with walls and other parts it takes this fraction of the part's equal-area radius as
#: its radius (Hertz with radius 0 has no stiffness). Ball-corner contacts take R* = r, as at every
#: vertex of the chamber (drumsim.geometry).
SHARP_CORNER_STIFFNESS = 0.1
FACE, EDGE = 0, 1  # cell kinds


@dataclass(frozen=True)
class PartCells:
    """The cells of one part's perimeter, C cells, and the feature tables the kernels bin with.

    Cell arrays (C,): ``feature`` (0..n-1 faces, n..2n-1 corners), ``kind`` (FACE or EDGE), ``s0``
    [m] start and ``length`` [m] along the perimeter. Feature tables (2n,): ``cell0`` (first cell),
    ``ncell``, ``feature_s0`` [m], ``feature_length`` [m]."""

    feature: np.ndarray
    kind: np.ndarray
    s0: np.ndarray
    length: np.ndarray
    cell0: np.ndarray
    ncell: np.ndarray
    feature_s0: np.ndarray
    feature_length: np.ndarray

    @property
    def n(self) -> int:
        return len(self.feature)


@dataclass(frozen=True, eq=False)
class PartOutline:
    """A part's outline in its own frame, the centroid at the origin."""

    inner: np.ndarray  # (n, 2) [m], counter-clockwise inner vertices; (1, 2) zeros for a round part
    rho: float  # m, edge radius (the radius of a round part)
    round: bool

    @property
    def n(self) -> int:
        return len(self.inner)

    def face_lengths(self) -> np.ndarray:
        """(n,) [m] length of each flat side (0 for a round part)."""
        if self.round:
            return np.zeros(1)
        return np.hypot(*(np.roll(self.inner, -1, axis=0) - self.inner).T)

    def corner_turns(self) -> np.ndarray:
        """(n,) [rad] how far the outline's normal turns at each corner (2 pi for a round part)."""
        if self.round:
            return np.array([2 * math.pi])
        e = np.roll(self.inner, -1, axis=0) - self.inner
        a = np.arctan2(-e[:, 0], e[:, 1])  # outward normal of face k
        return np.mod(a - np.roll(a, 1), 2 * math.pi)

    @property
    def perimeter(self) -> float:
        """m: the sides plus 2 pi rho."""
        return float(self.face_lengths().sum() + self.rho * self.corner_turns().sum())

    @property
    def area(self) -> float:
        return self._moments()[0]

    @property
    def polar_moment(self) -> float:
        """J [m^4], the outline's polar second moment of area about its centroid."""
        return self._moments()[1]

    @property
    def bounding_radius(self) -> float:
        """m: no point of the outline is farther from the centroid."""
        return float(np.max(np.hypot(*self.inner.T)) + self.rho)

    @property
    def equal_area_radius(self) -> float:
        return math.sqrt(self.area / math.pi)

    @property
    def corner_stiffness_radius(self) -> float:
        """Radius [m] a corner has for the stiffness of part-wall and part-part contacts."""
        return self.rho if self.rho > 0 else SHARP_CORNER_STIFFNESS * self.equal_area_radius

    def _moments(self) -> tuple[float, float]:
        area, _, j = _moments_about(self.inner, self.rho, self.round)
        return area, j

    def mass_properties(self, density: float, thickness: float | None) -> tuple[float, float, float]:
        """(mass [kg], inertia about the axis through the centroid [kg m^2], thickness used [m])."""
        t = 4.0 / 3.0 * self.equal_area_radius if thickness is None else float(thickness)
        return density * self.area * t, density * self.polar_moment * t, t

    def cells(self, face_cells: int = FACE_CELLS, corner_cells: int = CORNER_CELLS,
              round_cells: int = ROUND_CELLS) -> PartCells:
        """The perimeter cells (see the module docstring)."""
        n = self.n
        lengths, turns = self.face_lengths(), self.corner_turns()
        flen = np.concatenate([lengths, self.rho * turns])  # (2n,) features: faces then corners
        if self.round:
            ncell = np.array([0, round_cells])
        else:
            ncell = np.concatenate([np.full(n, face_cells), np.full(n, corner_cells if self.rho > 0 else 1)])
        fs0 = np.zeros(2 * n)
        s = 0.0
        order = [0] if self.round else []
        if not self.round:
            for k in range(n):  # face k, then corner k + 1
                order += [k, n + (k + 1) % n]
        else:
            order = [0, 1]
        for f in order:
            fs0[f] = s
            s += flen[f]
        cell0 = np.zeros(2 * n, np.int64)
        feature, kind, c_s0, c_len = [], [], [], []
        c = 0
        for f in order:
            cell0[f] = c
            m = int(ncell[f])
            for q in range(m):
                feature.append(f)
                kind.append(FACE if (f < n or self.round) else EDGE)
                c_s0.append(fs0[f] + flen[f] * q / m)
                c_len.append(flen[f] / m)
            c += m
        return PartCells(np.array(feature, np.int64), np.array(kind, np.int64), np.array(c_s0), np.array(c_len),
                         cell0, ncell.astype(np.int64), fs0, flen)

    def points_at(self, s: np.ndarray) -> np.ndarray:
        """(M, 2) [m] the outline points at arc lengths ``s`` (M,) [m] from the start of face 0
        (part frame; taken modulo the perimeter)."""
        s = np.mod(np.asarray(s, float), self.perimeter)
        if self.round:
            a = s / self.rho
            return self.rho * np.stack([np.cos(a), np.sin(a)], axis=1)
        cells = self.cells(1, 1, 1)
        n = self.n
        e = np.roll(self.inner, -1, axis=0) - self.inner
        a = np.arctan2(-e[:, 0], e[:, 1])
        out = np.zeros((len(s), 2))
        for f in range(2 * n):
            lo, ln = cells.feature_s0[f], cells.feature_length[f]
            sel = (s >= lo) & (s <= lo + ln) if ln > 0 else np.zeros(len(s), bool)
            if not sel.any():
                continue
            u = (s[sel] - lo) / ln
            if f < n:
                start = self.inner[f] + self.rho * np.array([math.cos(a[f]), math.sin(a[f])])
                out[sel] = start + u[:, None] * e[f]
            else:
                k = f - n
                ang = a[k - 1] + u * self.corner_turns()[k]
                out[sel] = self.inner[k] + self.rho * np.stack([np.cos(ang), np.sin(ang)], axis=1)
        return out

    def polyline(self, per_corner: int = 16) -> np.ndarray:
        """(M, 2) [m] points round the outline (closed: the last equals the first), part frame."""
        if self.round:
            t = np.linspace(0.0, 2 * math.pi, 8 * per_corner + 1)
            return self.rho * np.stack([np.cos(t), np.sin(t)], axis=1)
        e = np.roll(self.inner, -1, axis=0) - self.inner
        a = np.arctan2(-e[:, 0], e[:, 1])
        turns = self.corner_turns()
        pts = []
        for k in range(self.n):
            a0 = a[k - 1]
            t = a0 + turns[k] * np.linspace(0.0, 1.0, per_corner if self.rho > 0 else 1)
            pts.append(self.inner[k] + self.rho * np.stack([np.cos(t), np.sin(t)], axis=1))
        pts = np.concatenate(pts)
        return np.concatenate([pts, pts[:1]])


def _polygon_moments(v: np.ndarray) -> tuple[float, float, float, float]:
    """(A [m^2], x_c, y_c [m], J about the origin [m^4]) of the polygon v (k, 2), either way round."""
    x, y = v[:, 0], v[:, 1]
    x1, y1 = np.roll(x, -1), np.roll(y, -1)
    c = x * y1 - x1 * y
    a = 0.5 * c.sum()
    cx = ((x + x1) * c).sum() / (6 * a)
    cy = ((y + y1) * c).sum() / (6 * a)
    j = ((x * x + x * x1 + x1 * x1 + y * y + y * y1 + y1 * y1) * c).sum() / 12.0
    s = 1.0 if a > 0 else -1.0
    return s * a, cx, cy, s * j


def _moments_about(inner: np.ndarray, rho: float, round_: bool) -> tuple[float, np.ndarray, float]:
    """(area, centroid (2,), J about the centroid) of the rounded polygon: inner polygon + a
    rectangle rho deep on each side + a circular sector at each corner."""
    if round_:
        return math.pi * rho ** 2, inner[0].copy(), 0.5 * math.pi * rho ** 4
    pieces = [_polygon_moments(inner)]
    if rho > 0:
        n = len(inner)
        e = np.roll(inner, -1, axis=0) - inner
        out = np.stack([e[:, 1], -e[:, 0]], axis=1) / np.hypot(e[:, 0], e[:, 1])[:, None]
        a = np.arctan2(out[:, 1], out[:, 0])
        for k in range(n):
            k1 = (k + 1) % n
            pieces.append(_polygon_moments(np.array([inner[k], inner[k1], inner[k1] + rho * out[k],
                                                     inner[k] + rho * out[k]])))
            a0, turn = a[k - 1], (a[k] - a[k - 1]) % (2 * math.pi)
            area = 0.5 * rho ** 2 * turn
            arm = 4 * rho * math.sin(turn / 2) / (3 * turn)
            mid = a0 + turn / 2
            c = inner[k] + arm * np.array([math.cos(mid), math.sin(mid)])
            j_apex = rho ** 4 * turn / 4
            j_origin = j_apex - area * arm ** 2 + area * float(c @ c)
            pieces.append((area, c[0], c[1], j_origin))
    area = sum(p[0] for p in pieces)
    centroid = np.array([sum(p[0] * p[1] for p in pieces), sum(p[0] * p[2] for p in pieces)]) / area
    j = sum(p[3] for p in pieces) - area * float(centroid @ centroid)
    return area, centroid, j


def _nominal_vertices(part: "Part") -> np.ndarray:
    """(n, 2) [m] the nominal (outer) outline of a polygonal part, counter-clockwise."""
    where = f"part '{part.name}'"
    if part.shape == "rectangle":
        w, h = part.size
        return np.array([[-w / 2, -h / 2], [w / 2, -h / 2], [w / 2, h / 2], [-w / 2, h / 2]])
    if part.sides:
        n = int(part.sides)
        a = -math.pi / 2 + math.pi / n + 2 * math.pi * np.arange(n) / n  # a flat side at the bottom
        return part.radius * np.stack([np.cos(a), np.sin(a)], axis=1)
    v = np.array(part.vertices, dtype=float)
    if len(v) < 3:
        raise SceneError(f"{where}: vertices: {len(v)} given, a polygon needs at least 3")
    e = np.roll(v, -1, axis=0) - v
    cross = e[:, 0] * np.roll(e[:, 1], -1) - e[:, 1] * np.roll(e[:, 0], -1)
    scale = float(np.max(np.abs(v))) ** 2
    if np.all(cross < -1e-12 * scale):
        v, cross = v[::-1].copy(), -cross
    turning = np.sum(np.mod(np.arctan2(np.roll(e[:, 1], -1), np.roll(e[:, 0], -1)) - np.arctan2(e[:, 1], e[:, 0]),
                            2 * math.pi))
    if not (np.all(cross > 1e-12 * scale) and abs(turning - 2 * math.pi) < 1e-6):
        raise SceneError(f"{where}: vertices {v.tolist()} must outline a convex polygon, every corner turning "
                         "the same way (allowed: convex, no three vertices in line, no crossing sides)")
    return v


@lru_cache(maxsize=256)
def _outline_cached(part: "Part") -> PartOutline:
    where = f"part '{part.name}'"
    if part.shape == "round":
        return PartOutline(np.zeros((1, 2)), float(part.radius), True)
    v = _nominal_vertices(part)
    rho = float(part.edge_radius)
    n = len(v)
    e = np.roll(v, -1, axis=0) - v
    out = np.stack([e[:, 1], -e[:, 0]], axis=1) / np.hypot(e[:, 0], e[:, 1])[:, None]
    h = np.einsum("ij,ij->i", out, v) - rho  # side k's line: out_k . x = h_k, moved in by rho
    inner = np.zeros_like(v)
    for k in range(n):
        a, b = out[k - 1], out[k]
        m = np.array([a, b])
        inner[k] = np.linalg.solve(m, [h[k - 1], h[k]])
    ei = np.roll(inner, -1, axis=0) - inner
    if rho > 0 and not np.all(np.einsum("ij,ij->i", ei, e) > 1e-9 * np.einsum("ij,ij->i", e, e)):
        shortest = float(np.min(np.hypot(e[:, 0], e[:, 1])))
        raise SceneError(f"{where}: edge_radius {rho} m is too large for its outline: rounding the corners "
                         f"inside it leaves no flat side (allowed: well below the shortest side {shortest:.4g} m "
                         "and the inradius)")
    _, centroid, _ = _moments_about(inner, rho, False)
    return PartOutline(inner - centroid, rho, False)


def part_outline(part: "Part") -> PartOutline:
    """The outline of ``part`` (a :class:`drumsim.scene.Part`), centroid at the origin; refuses a
    concave polygon and an edge radius the outline cannot hold."""
    return _outline_cached(part)


def nominal_offset(part: "Part") -> np.ndarray:
    """(2,) [m]: where the centroid lies in the coordinates the part's vertices were given in."""
    if part.shape != "polygon" or part.sides:
        return np.zeros(2)
    v = _nominal_vertices(part)
    return _moments_about(v, 0.0, False)[1]


@dataclass(frozen=True)
class SceneParts:
    """Every part of a scene as arrays, P parts, in scene order; what the backends are built from.

    ``inner`` (V, 2) [m] all inner vertices, part p's rows ``start[p]:start[p + 1]``; ``rho`` (P,)
    [m]; ``stiffness_radius`` (P,) [m]; ``bound`` (P,) [m] bounding radii; ``free`` (P,) bool;
    ``material`` (P,) index into Scene.materials; ``mass``, ``inertia`` (P,) [kg, kg m^2] (free parts;
    a fixed part moves with the chamber); ``place`` (P, 3): a fixed part's centroid x, y [m] and
    angle [rad] in the chamber's body frame; ``position``, ``velocity`` (P, 2), ``angle``,
    ``spin`` (P,): the start of a free part (lab frame; for fixed parts at t = 0). Cells: ``cells``
    per part, flattened into ``cell_part`` (C,) and the feature tables ``feature_start`` (P + 1,),
    ``cell0``, ``ncell``, ``feature_s0``, ``feature_length`` (2 sum(n),), cell ids global."""

    names: tuple[str, ...]
    outlines: tuple[PartOutline, ...]
    inner: np.ndarray
    start: np.ndarray
    rho: np.ndarray
    stiffness_radius: np.ndarray
    bound: np.ndarray
    free: np.ndarray
    material: np.ndarray
    mass: np.ndarray
    inertia: np.ndarray
    thickness: np.ndarray
    place: np.ndarray
    position: np.ndarray
    velocity: np.ndarray
    angle: np.ndarray
    spin: np.ndarray
    cells: tuple[PartCells, ...]
    cell_part: np.ndarray
    cell_start: np.ndarray
    feature_start: np.ndarray
    cell0: np.ndarray
    ncell: np.ndarray
    feature_s0: np.ndarray
    feature_length: np.ndarray

    @property
    def n(self) -> int:
        return len(self.names)

    @property
    def n_cells(self) -> int:
        return len(self.cell_part)


def scene_parts_arrays(scene) -> SceneParts:
    """The parts of ``scene`` as :class:`SceneParts`."""
    mat_index = {m.name: k for k, m in enumerate(scene.materials)}
    outlines = tuple(part_outline(p) for p in scene.parts)
    start = np.concatenate([[0], np.cumsum([o.n for o in outlines])]).astype(np.int64)
    inner = np.concatenate([o.inner for o in outlines]) if outlines else np.zeros((0, 2))
    props = [o.mass_properties(scene.material(p.material).density, p.thickness) for o, p in zip(outlines, scene.parts)]
    cells = tuple(o.cells() for o in outlines)
    cell_start = np.concatenate([[0], np.cumsum([c.n for c in cells])]).astype(np.int64)
    fstart = np.concatenate([[0], np.cumsum([2 * o.n for o in outlines])]).astype(np.int64)
    cat = (lambda xs, dtype=float: np.concatenate(xs).astype(dtype) if xs else np.zeros(0, dtype))
    m = scene.motion
    angle0, off0 = float(m.angle(0.0)), np.asarray(m.offset(0.0), float)
    c0, s0 = math.cos(angle0), math.sin(angle0)
    position, angle = [], []
    for p in scene.parts:
        if p.is_free:
            position.append(p.position)
            angle.append(p.angle)
        else:
            x, y = p.position
            position.append((off0[0] + c0 * x - s0 * y, off0[1] + s0 * x + c0 * y))
            angle.append(angle0 + p.angle)
    P = len(scene.parts)
    return SceneParts(
        names=tuple(p.name for p in scene.parts), outlines=outlines, inner=inner, start=start,
        rho=np.array([o.rho for o in outlines]), stiffness_radius=np.array([o.corner_stiffness_radius for o in outlines]),
        bound=np.array([o.bounding_radius for o in outlines]), free=np.array([p.is_free for p in scene.parts], bool),
        material=np.array([mat_index[p.material] for p in scene.parts], np.int64),
        mass=np.array([x[0] for x in props]), inertia=np.array([x[1] for x in props]),
        thickness=np.array([x[2] for x in props]),
        place=np.array([[*p.position, p.angle] for p in scene.parts], float).reshape(P, 3),
        position=np.array(position, float).reshape(P, 2),
        velocity=np.array([p.velocity for p in scene.parts], float).reshape(P, 2),
        angle=np.array(angle, float), spin=np.array([p.spin for p in scene.parts], float),
        cells=cells, cell_part=cat([np.full(c.n, k) for k, c in enumerate(cells)], np.int64),
        cell_start=cell_start, feature_start=fstart,
        cell0=cat([c.cell0 + cell_start[k] for k, c in enumerate(cells)], np.int64),
        ncell=cat([c.ncell for c in cells], np.int64), feature_s0=cat([c.feature_s0 for c in cells]),
        feature_length=cat([c.feature_length for c in cells]))
