"""The chamber's surfaces in its body frame, and where a ball touches them (Table 1, vector form).

Three kinds of surface, each a row of one array so that a backend can loop over them fast:

=========  ====================================  =========================================
kind       signed distance from surface to x     unit normal n (surface -> ball)
=========  ====================================  =========================================
segment    ``|x - q|``, q the closest point      ``(x - q)/|x - q|``  (flat, or vertex at an end)
concave    ``R_w - |x - c|`` (inside a drum)     ``(c - x)/|c - x|``
convex     ``|x - c| - R_o`` (outside a round)   ``(x - c)/|x - c|``
=========  ====================================  =========================================

A ball of radius r touches when the overlap ``delta = r - distance`` is > 0. Segments are
two-sided (a lifter can be hit from either face) and their ends act as vertices.

Curvature for Hertz (see :func:`drumsim.effects.contact.effective_radius`): segments 0, concave
``-1/R_w``, convex ``+1/R_o``. A vertex (segment end, polygon corner, lifter tip) is, as PAPER.md
says, a convex surface of radius 0 for the *geometry*; for the *stiffness* it is given curvature 0
(R* = r), as in LIGGGHTS mesh walls: with R_o -> 0 Hertz would give zero stiffness and balls would
pass through corners.

The scalar functions are plain Python; the Hertz backend compiles the same functions with numba.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from .scene import Chamber

WALL, PART = 1, 2  # surface classes; ball-ball contacts are class 0
CONTACT_CLASSES = {0: "ball-ball", WALL: "ball-wall", PART: "ball-part"}


def segment_distance(px: float, py: float, ax: float, ay: float, bx: float, by: float):
    """Distance from (px, py) to segment a-b, unit normal from the segment to the point, and
    whether the closest point is an end (vertex contact). Returns (d, nx, ny, at_vertex)."""
    ex, ey = bx - ax, by - ay
    ll = ex * ex + ey * ey
    s = ((px - ax) * ex + (py - ay) * ey) / ll
    at_vertex = False
    if s <= 0.0:
        s, at_vertex = 0.0, True
    elif s >= 1.0:
        s, at_vertex = 1.0, True
    dx, dy = px - (ax + s * ex), py - (ay + s * ey)
    d = math.sqrt(dx * dx + dy * dy)
    if d > 0.0:
        return d, dx / d, dy / d, at_vertex
    return 0.0, -ey / math.sqrt(ll), ex / math.sqrt(ll), at_vertex


def concave_distance(px: float, py: float, cx: float, cy: float, radius: float):
    """Signed distance inside a circular wall and its normal (towards the centre): (d, nx, ny)."""
    dx, dy = cx - px, cy - py
    r = math.sqrt(dx * dx + dy * dy)
    if r > 0.0:
        return radius - r, dx / r, dy / r
    return radius, 0.0, 1.0


def convex_distance(px: float, py: float, cx: float, cy: float, radius: float):
    """Signed distance outside a round obstacle and its outward normal: (d, nx, ny)."""
    dx, dy = px - cx, py - cy
    r = math.sqrt(dx * dx + dy * dy)
    if r > 0.0:
        return r - radius, dx / r, dy / r
    return -radius, 0.0, 1.0


@dataclass(frozen=True)
class ChamberGeometry:
    """A chamber's surfaces as arrays, body frame, SI.

    Surfaces are numbered segments first, then concave walls, then convex obstacles; a surface's
    number is its id in contact records.
    """

    segments: np.ndarray  # (S, 4) [m]: ax, ay, bx, by
    concave: np.ndarray  # (C, 3) [m]: cx, cy, R_w
    convex: np.ndarray  # (K, 3) [m]: cx, cy, R_o
    material: np.ndarray  # (S + C + K,) int: index into Scene.materials
    surface_class: np.ndarray  # (S + C + K,) int: WALL or PART
    closed: bool  # True if the wall encloses the balls (circle or polygon)
    polygon: np.ndarray  # (V, 2) [m] vertices of a polygonal wall, empty otherwise
    #: (B, 4, 2) [m] corners of the solid lifter bars (width > 0), counter-clockwise; a ball
    #: centre inside one is inside solid material, not in the chamber
    bars: np.ndarray = field(default_factory=lambda: np.zeros((0, 4, 2)))

    @property
    def n_surfaces(self) -> int:
        return len(self.segments) + len(self.concave) + len(self.convex)

    def outline(self, points_per_circle: int = 256) -> list[np.ndarray]:
        """Polylines (each (P, 2) [m], body frame) that draw every surface."""
        lines = [s.reshape(2, 2) for s in self.segments]
        t = np.linspace(0.0, 2 * math.pi, points_per_circle + 1)
        ring = np.stack([np.cos(t), np.sin(t)], axis=1)
        lines += [c[:2] + c[2] * ring for c in self.concave]
        lines += [c[:2] + c[2] * ring for c in self.convex]
        return lines

    def inside(self, points: np.ndarray) -> np.ndarray:
        """(N,) bool: body-frame ``points`` (N, 2) inside the enclosing wall (all True if open)."""
        points = np.atleast_2d(points)
        ok = np.ones(len(points), dtype=bool)
        for c in self.concave:
            ok &= np.hypot(points[:, 0] - c[0], points[:, 1] - c[1]) < c[2]
        if len(self.polygon):
            v = self.polygon
            w = np.roll(v, -1, axis=0)
            cross = (w[:, 0] - v[:, 0])[None, :] * (points[:, 1:2] - v[None, :, 1]) - \
                    (w[:, 1] - v[:, 1])[None, :] * (points[:, 0:1] - v[None, :, 0])
            ok &= np.all(cross > 0.0, axis=1)  # counter-clockwise polygon
        for c in self.convex:
            ok &= np.hypot(points[:, 0] - c[0], points[:, 1] - c[1]) > c[2]
        for bar in self.bars:
            w = np.roll(bar, -1, axis=0)
            cross = (w[:, 0] - bar[:, 0])[None, :] * (points[:, 1:2] - bar[None, :, 1]) - \
                    (w[:, 1] - bar[:, 1])[None, :] * (points[:, 0:1] - bar[None, :, 0])
            ok &= ~np.all(cross > 0.0, axis=1)
        return ok

    def nearest(self, points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Signed distance [m] from each body-frame point (N, 2) to its nearest surface, and that
        surface's id: ((N,), (N,) int; inf and -1 if the chamber has no surface). :meth:`clearance`
        for many points, the same formulas (to the last bit), in blocks of bounded memory."""
        p = np.atleast_2d(np.asarray(points, float))
        n_s = self.n_surfaces
        if n_s == 0:
            return np.full(len(p), math.inf), np.full(len(p), -1, np.int64)
        block = max(1, 4_000_000 // n_s)
        if len(p) > block:
            parts = [self.nearest(p[k:k + block]) for k in range(0, len(p), block)]
            return np.concatenate([a for a, _ in parts]), np.concatenate([b for _, b in parts])
        cols = []
        px, py = p[:, 0:1], p[:, 1:2]
        if len(self.segments):
            ax, ay, bx, by = (self.segments[None, :, k] for k in range(4))
            ex, ey = bx - ax, by - ay
            s = np.clip(((px - ax) * ex + (py - ay) * ey) / (ex * ex + ey * ey), 0.0, 1.0)
            dx, dy = px - (ax + s * ex), py - (ay + s * ey)
            cols.append(np.sqrt(dx * dx + dy * dy))
        if len(self.concave):
            cx, cy, rw = (self.concave[None, :, k] for k in range(3))
            dx, dy = cx - px, cy - py
            cols.append(rw - np.sqrt(dx * dx + dy * dy))
        if len(self.convex):
            cx, cy, ro = (self.convex[None, :, k] for k in range(3))
            dx, dy = px - cx, py - cy
            cols.append(np.sqrt(dx * dx + dy * dy) - ro)
        d = np.concatenate(cols, axis=1)
        k = np.argmin(d, axis=1)
        return d[np.arange(len(p)), k], k.astype(np.int64)

    def clearance(self, x: float, y: float) -> float:
        """Smallest signed distance [m] from body-frame point (x, y) to any surface."""
        d = math.inf
        for s in self.segments:
            d = min(d, segment_distance(x, y, *s)[0])
        for c in self.concave:
            d = min(d, concave_distance(x, y, *c)[0])
        for c in self.convex:
            d = min(d, convex_distance(x, y, *c)[0])
        return d


def polygon_vertices(chamber: Chamber) -> np.ndarray:
    """(n, 2) [m] counter-clockwise vertices of a polygonal chamber, a flat side at the bottom."""
    n = chamber.sides
    k = np.arange(n)
    a = chamber.orientation - math.pi / 2 + math.pi / n + 2 * math.pi * k / n
    return chamber.radius * np.stack([np.cos(a), np.sin(a)], axis=1)


def _wall_point(chamber: Chamber, angle: float) -> np.ndarray:
    """Where the ray from the centre at ``angle`` meets the enclosing wall (body frame)."""
    u = np.array([math.cos(angle), math.sin(angle)])
    if chamber.shape != "polygon":
        return chamber.radius * u
    v = polygon_vertices(chamber)
    best = math.inf
    for a, b in zip(v, np.roll(v, -1, axis=0)):
        e = b - a
        den = u[0] * (-e[1]) - u[1] * (-e[0])
        if abs(den) < 1e-15:
            continue
        t = (a[0] * (-e[1]) - a[1] * (-e[0])) / den  # distance along the ray
        s = (u[0] * a[1] - u[1] * a[0]) / den
        if t > 0 and -1e-12 <= s <= 1 + 1e-12:
            best = min(best, t)
    return best * u


def lifter_segments(chamber: Chamber) -> list[np.ndarray]:
    """Each lifter as segments (ax, ay, bx, by): a plate, or a bar's two sides and top."""
    return _lifters(chamber)[0]


def lifter_bars(chamber: Chamber) -> np.ndarray:
    """(B, 4, 2) [m] corners of each lifter bar of width > 0, counter-clockwise, from its base
    (pushed out to the wall: the bar is solid down to it) to its top."""
    return _lifters(chamber)[1]


def _lifters(chamber: Chamber) -> tuple[list[np.ndarray], np.ndarray]:
    out, bars = [], []
    for lifter in chamber.lifters:
        for k in range(int(lifter.count)):
            a = lifter.angle + 2 * math.pi * k / lifter.count
            u = np.array([math.cos(a), math.sin(a)])
            t = np.array([-u[1], u[0]])
            base = _wall_point(chamber, a)
            if lifter.width == 0.0:
                out.append(np.concatenate([base, base - lifter.height * u]))
            else:
                h = 0.5 * lifter.width * t
                # the sides start a little inside the wall so that no gap opens at the base
                b0, b1 = base + h + 0.02 * lifter.height * u, base - h + 0.02 * lifter.height * u
                t0, t1 = base + h - lifter.height * u, base - h - lifter.height * u
                out += [np.concatenate([b0, t0]), np.concatenate([t0, t1]), np.concatenate([t1, b1])]
                # the solid: from behind the wall (a polygon side may lie outside the circle
                # through the base point) to the top; counter-clockwise
                back = 0.1 * lifter.height * u
                corners = np.array([t0, t1, base - h + back, base + h + back])
                c = corners - corners.mean(axis=0)
                if np.sum(c[:, 0] * np.roll(c[:, 1], -1) - np.roll(c[:, 0], -1) * c[:, 1]) < 0:
                    corners = corners[::-1]
                bars.append(corners)
    return out, np.array(bars, dtype=float).reshape(-1, 4, 2)


def chamber_geometry(chamber: Chamber, material_index: dict[str, int]) -> ChamberGeometry:
    """The surfaces of ``chamber``; ``material_index`` maps a material name to its index."""
    wall_mat = material_index[chamber.material]
    segs: list[np.ndarray] = []
    seg_mat: list[int] = []
    polygon = np.zeros((0, 2))
    if chamber.shape == "polygon":
        polygon = polygon_vertices(chamber)
        for a, b in zip(polygon, np.roll(polygon, -1, axis=0)):
            segs.append(np.concatenate([a, b]))
            seg_mat.append(wall_mat)
    for s in lifter_segments(chamber):
        segs.append(s)
        seg_mat.append(wall_mat)
    for w in chamber.walls:
        segs.append(np.array([*w.start, *w.end], dtype=float))
        seg_mat.append(material_index[w.material or chamber.material])
    concave = np.array([[0.0, 0.0, chamber.radius]]) if chamber.shape == "circle" else np.zeros((0, 3))
    convex = np.array([[*o.center, o.radius] for o in chamber.obstacles], dtype=float).reshape(-1, 3)
    conv_mat = [material_index[o.material or chamber.material] for o in chamber.obstacles]
    material = np.array(seg_mat + [wall_mat] * len(concave) + conv_mat, dtype=np.int64)
    surface_class = np.array([WALL] * (len(segs) + len(concave)) + [PART] * len(convex), dtype=np.int64)
    return ChamberGeometry(
        segments=np.array(segs, dtype=float).reshape(-1, 4),
        concave=concave,
        convex=convex,
        material=material,
        surface_class=surface_class,
        closed=chamber.shape != "open",
        polygon=polygon,
        bars=lifter_bars(chamber),
    )


# --- rigid parts: rounded convex polygons in the part's own frame (drumsim.parts builds them) ------


def rounded_polygon_distance(px: float, py: float, verts: np.ndarray, rho: float):
    """Where the point (px, py) [m] (part frame) is against a part's outline: the rounded convex
    polygon made of the inner polygon ``verts`` (n, 2) [m] (counter-clockwise; n = 1 for a round
    part) grown by the edge radius ``rho`` [m] (the Minkowski sum with a disc; rho 0: sharp).

    Returns (d, nx, ny, curvature, feature, frac): the signed distance [m] (negative inside), the
    outward unit normal at the nearest outline point, its curvature [1/m] for Hertz (a face 0, a
    rounded corner 1/rho, a sharp corner 0 as every vertex, see the module docstring), and which
    feature it is on: face k (0 <= k < n, from verts[k] to verts[k+1]) at fraction ``frac`` of its
    length, or corner n + k (at verts[k]) at fraction ``frac`` of the turn of its normal, from face
    k-1's normal to face k's. A round part is corner 1, ``frac`` its polar angle / 2 pi."""
    n = verts.shape[0]
    if n == 1:
        dx, dy = px - verts[0, 0], py - verts[0, 1]
        r = math.sqrt(dx * dx + dy * dy)
        nx, ny = (dx / r, dy / r) if r > 0.0 else (0.0, 1.0)
        frac = math.atan2(ny, nx) / (2.0 * math.pi)
        if frac < 0.0:
            frac += 1.0
        return r - rho, nx, ny, 1.0 / rho, 1, frac
    best, kb, sb = math.inf, 0, 0.0
    inside = True
    for k in range(n):
        ax, ay = verts[k, 0], verts[k, 1]
        k1 = k + 1 if k + 1 < n else 0
        ex, ey = verts[k1, 0] - ax, verts[k1, 1] - ay
        s = ((px - ax) * ex + (py - ay) * ey) / (ex * ex + ey * ey)
        s = 0.0 if s < 0.0 else 1.0 if s > 1.0 else s
        dx, dy = px - (ax + s * ex), py - (ay + s * ey)
        d2 = dx * dx + dy * dy
        if d2 < best:
            best, kb, sb = d2, k, s
        if ex * (py - ay) - ey * (px - ax) < 0.0:
            inside = False
    k1 = kb + 1 if kb + 1 < n else 0
    ex, ey = verts[k1, 0] - verts[kb, 0], verts[k1, 1] - verts[kb, 1]
    length = math.sqrt(ex * ex + ey * ey)
    fx, fy = ey / length, -ex / length  # outward normal of face kb
    dist = math.sqrt(best)
    if inside or dist == 0.0:
        return -dist - rho, fx, fy, 0.0, kb, sb
    nx, ny = (px - verts[kb, 0] - sb * ex) / dist, (py - verts[kb, 1] - sb * ey) / dist
    if 0.0 < sb < 1.0:
        return dist - rho, nx, ny, 0.0, kb, sb
    c = kb if sb == 0.0 else k1  # the corner
    cp = c - 1 if c > 0 else n - 1
    c1 = c + 1 if c + 1 < n else 0
    # normals of the faces before (cp) and after (c) the corner
    ax, ay = verts[c, 0] - verts[cp, 0], verts[c, 1] - verts[cp, 1]
    la = math.sqrt(ax * ax + ay * ay)
    bx, by = verts[c1, 0] - verts[c, 0], verts[c1, 1] - verts[c, 1]
    lb = math.sqrt(bx * bx + by * by)
    pax, pay, pbx, pby = ay / la, -ax / la, by / lb, -bx / lb
    turn = math.atan2(pax * pby - pay * pbx, pax * pbx + pay * pby)
    got = math.atan2(pax * ny - pay * nx, pax * nx + pay * ny)
    frac = min(max(got / turn, 0.0), 1.0) if turn > 0.0 else 0.0
    return dist - rho, nx, ny, (1.0 / rho if rho > 0.0 else 0.0), n + c, frac


def perimeter_cell(feature: int, frac: float, cell0: np.ndarray, ncell: np.ndarray, s0: np.ndarray,
                   length: np.ndarray):
    """(cell index, arc length s [m] from the start of face 0) of the outline point on ``feature``
    at ``frac`` (:func:`rounded_polygon_distance`), from one part's feature tables (2n,): first
    cell, cells, start s [m] and length [m] of each feature (:meth:`drumsim.parts.PartOutline.cells`)."""
    m = ncell[feature]
    q = int(frac * m)
    return cell0[feature] + (q if q < m else m - 1), s0[feature] + frac * length[feature]


# --- kinematics of one point, scalar (the kernels compile these; backends/compiled.py) ----------


def body_from_lab(x: float, y: float, c: float, s: float, ox: float, oy: float):
    """Lab point (x, y) [m] in the body frame of a chamber at angle theta (c = cos, s = sin) and
    centre (ox, oy) [m]: R(-theta) (p - o)."""
    rx, ry = x - ox, y - oy
    return c * rx + s * ry, -s * rx + c * ry


def lab_from_body(bx: float, by: float, c: float, s: float):
    """Body-frame vector (bx, by) turned into the lab frame: R(theta) b (add the centre for a point)."""
    return c * bx - s * by, s * bx + c * by


def rigid_point_velocity(px: float, py: float, ox: float, oy: float, vx: float, vy: float, omega: float):
    """Velocity [m/s] of the lab point (px, py) [m] carried by a rigid body whose centre (ox, oy)
    moves at (vx, vy) [m/s] and which turns at omega [rad/s]: v + omega x (p - o)."""
    return vx - omega * (py - oy), vy + omega * (px - ox)


def contact_lever(radius: float, delta: float) -> float:
    """Distance [m] from a ball's centre to its contact point at overlap ``delta``: mid-overlap,
    r - delta/2, so that a pair's equal and opposite forces conserve angular momentum."""
    return radius - 0.5 * delta


def to_body_frame(points: np.ndarray, angle: float, offset: np.ndarray) -> np.ndarray:
    """Lab-frame points (..., 2) [m] to the chamber's body frame at chamber pose (angle, offset)."""
    c, s = math.cos(angle), math.sin(angle)
    d = np.asarray(points) - offset
    return np.stack([c * d[..., 0] + s * d[..., 1], -s * d[..., 0] + c * d[..., 1]], axis=-1)


def to_lab_frame(points: np.ndarray, angle: float, offset: np.ndarray) -> np.ndarray:
    """Body-frame points (..., 2) [m] to the lab frame at chamber pose (angle, offset)."""
    c, s = math.cos(angle), math.sin(angle)
    p = np.asarray(points)
    return np.stack([c * p[..., 0] - s * p[..., 1], s * p[..., 0] + c * p[..., 1]], axis=-1) + offset
