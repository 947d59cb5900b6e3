"""The balls a run starts with: radii, masses, inertias and positions, from a scene and a seed.

Every backend starts from the same :class:`InitialBalls`, so that masses and inertias are the
paper's spheres (m = 4/3 pi r^3 rho, I = 2/5 m r^2) on every backend.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .errors import SceneError
from .geometry import ChamberGeometry, chamber_geometry, to_body_frame, to_lab_frame
from .scene import Scene


def sphere_mass(radius, density):
    """m = 4/3 pi r^3 rho [kg]."""
    return 4.0 / 3.0 * math.pi * np.asarray(radius) ** 3 * density


def sphere_inertia(mass, radius):
    """I = 2/5 m r^2 [kg m^2], about a diameter."""
    return 0.4 * np.asarray(mass) * np.asarray(radius) ** 2


@dataclass(frozen=True)
class InitialBalls:
    """Per-ball arrays, N balls, lab frame at the start of settling (or t = 0 without settling)."""

    radii: np.ndarray  # (N,) [m]
    species: np.ndarray  # (N,) int, index into Scene.species
    material: np.ndarray  # (N,) int, index into Scene.materials
    masses: np.ndarray  # (N,) [kg]
    inertias: np.ndarray  # (N,) [kg m^2]
    positions: np.ndarray  # (N, 2) [m]
    velocities: np.ndarray  # (N, 2) [m/s]
    spins: np.ndarray  # (N,) [rad/s]

    @property
    def n(self) -> int:
        return len(self.radii)


def material_index(scene: Scene) -> dict[str, int]:
    return {m.name: k for k, m in enumerate(scene.materials)}


def scene_geometry(scene: Scene) -> ChamberGeometry:
    return chamber_geometry(scene.chamber, material_index(scene))


#: Largest displacement of a placed ball from its lattice site, in units of the largest radius
#: of its size class. Less than the 0.05 r_max of clearance every site has from the surfaces.
JITTER = 0.04

#: The placement lattices tried in turn, loosest first: (spacing, clearance, jitter) in units of
#: the largest radius of a size class. Sites are ``spacing`` apart, ``clearance`` from every surface
#: and ``clearance`` (r + r') from balls already placed, and a ball is jittered by up to
#: ``jitter``: spacing - 2 >= 2 jitter and clearance - 1 >= jitter, so no two balls and no ball
#: and surface overlap. The first suits every bundled scene and is tried first so that their
#: placements stay as they were; the tighter ones (hexagonal packing of 0.90 of the area at 2.01)
#: take the denser beds up to MAX_FILL. What the tightest can take is what scene validation
#: allows (:func:`placement_capacity`).
LATTICES = ((2.2, 1.05, JITTER), (2.1, 1.03, 0.02), (2.04, 1.015, 0.01), (2.01, 1.006, 0.004))


def initial_balls(scene: Scene, seed: int = 0) -> InitialBalls:
    """The balls of ``scene``: explicit ones as given, or species counts placed at random (seeded).

    Random placement: sites of a hexagonal lattice with spacing 2.2 r inside the chamber (body
    frame, at the chamber's pose at t = 0) and clear of every surface, larger balls first; the balls
    take the lowest free sites (so the bed settles fast) in random order, each jittered by up to
    JITTER r. A fill that needs more sites than fit is refused.
    """
    rng = np.random.default_rng(seed)
    mat_index = material_index(scene)
    names = [s.name for s in scene.species]
    if scene.initial.balls:
        balls = scene.initial.balls
        species = np.array([names.index(b.species) for b in balls], dtype=np.int64)
        radii = np.array([b.radius if b.radius is not None else scene.species[k].radius.average
                          for b, k in zip(balls, species)])
        positions = np.array([b.position for b in balls], dtype=float)
        velocities = np.array([b.velocity for b in balls], dtype=float)
        spins = np.array([b.spin for b in balls], dtype=float)
        _check_explicit_balls(scene, positions, radii)
    else:
        counts = scene.ball_counts()
        species = np.repeat(np.arange(len(counts)), counts).astype(np.int64)
        radii = np.concatenate([s.radius.sample(rng, n) for s, n in zip(scene.species, counts)])
        order = rng.permutation(len(radii))
        species, radii = species[order], radii[order]
        positions = _lattice_positions(scene, scene_geometry(scene), radii, rng)
        velocities = np.zeros_like(positions)
        spins = np.zeros(len(radii))
    densities = np.array([scene.material(scene.species[k].material).density for k in species])
    masses = sphere_mass(radii, densities)
    return InitialBalls(
        radii=radii, species=species,
        material=np.array([mat_index[scene.species[k].material] for k in species], dtype=np.int64),
        masses=masses, inertias=sphere_inertia(masses, radii),
        positions=positions, velocities=velocities, spins=spins,
    )


def part_clearance(scene: Scene, points: np.ndarray, reach: float = math.inf) -> np.ndarray:
    """(N,) [m] smallest signed distance from the lab points (N, 2) to the outline of any rigid part
    at its start, so that placement never puts a ball inside a part; inf without parts, and for a
    point farther than ``reach`` [m] from every part's bounding circle."""
    from .geometry import rounded_polygon_distance
    from .parts import scene_parts_arrays

    points = np.atleast_2d(np.asarray(points, float))
    out = np.full(len(points), math.inf)
    if not scene.parts:
        return out
    sp = scene_parts_arrays(scene)
    for p in range(sp.n):
        local = to_body_frame(points, float(sp.angle[p]), sp.position[p])
        verts = sp.inner[sp.start[p]:sp.start[p + 1]]
        near = np.hypot(local[:, 0], local[:, 1]) < sp.bound[p] + reach
        for k in np.flatnonzero(near):
            out[k] = min(out[k], rounded_polygon_distance(local[k, 0], local[k, 1], verts, float(sp.rho[p]))[0])
    return out


def _check_explicit_balls(scene: Scene, positions: np.ndarray, radii: np.ndarray) -> None:
    """Refuse hand-placed balls that start inside a surface, outside the chamber or inside each other
    (touching, overlap 0, is allowed)."""
    geom = scene_geometry(scene)
    angle0, offset0 = float(scene.motion.angle(0.0)), scene.motion.offset(0.0)
    body = to_body_frame(positions, angle0, offset0)
    inside = geom.inside(body)
    for k, (p, r) in enumerate(zip(body, radii)):
        where = f"initial.balls[{k}] at ({positions[k, 0]:.6g}, {positions[k, 1]:.6g}) m"
        if not inside[k]:
            raise SceneError(f"{where}: lies outside the chamber")
        overlap = r - geom.clearance(*p)
        if overlap > 1e-9 * r:
            raise SceneError(f"{where}: overlaps a surface by {overlap:.3g} m (allowed: 0, touching)")
    into_part = radii - part_clearance(scene, positions)
    if (into_part > 1e-9 * radii).any():
        k = int(np.argmax(into_part))
        raise SceneError(f"initial.balls[{k}] at ({positions[k, 0]:.6g}, {positions[k, 1]:.6g}) m: overlaps a part by "
                         f"{into_part[k]:.3g} m (allowed: 0, touching)")
    d = np.linalg.norm(positions[:, None, :] - positions[None, :, :], axis=2)
    overlap = radii[:, None] + radii[None, :] - d - 1e-9 * radii[:, None]
    np.fill_diagonal(overlap, -1.0)
    if (overlap > 0).any():
        i, j = np.unravel_index(np.argmax(overlap), overlap.shape)
        raise SceneError(f"initial.balls[{i}] and [{j}] overlap by {overlap[i, j]:.3g} m (allowed: 0, touching)")


def _lattice_positions(scene: Scene, geom: ChamberGeometry, radii: np.ndarray,
                       rng: np.random.Generator) -> np.ndarray:
    """Positions (N, 2) [m] for balls of ``radii``, larger balls first, each size class on its
    own lattice (the loosest of :data:`LATTICES` that has room) clear of the surfaces, of the solid
    lifter bars and parts, and of the balls already placed."""
    g = np.asarray(scene.gravity)
    down = g / np.linalg.norm(g) if np.linalg.norm(g) > 0 else np.array([0.0, -1.0])
    angle0, offset0 = float(scene.motion.angle(0.0)), scene.motion.offset(0.0)
    positions = np.zeros((len(radii), 2))
    placed = np.zeros(len(radii), dtype=bool)
    # size classes: balls within 20 % of the largest remaining radius share a lattice
    order = np.argsort(-radii, kind="stable")
    while not placed.all():
        todo = order[~placed[order]]
        r_max = radii[todo[0]]
        group = todo[radii[todo] >= 0.8 * r_max]
        tries = [(r_max, *lattice) for lattice in LATTICES]
        if not placed.any():  # last: the lattice scene validation counted (largest possible radius)
            tries.append((max(r_max, scene.max_radius), *LATTICES[-1]))
        for size, spacing, clearance, jitter in tries:
            lab = _free_sites(scene, geom, size, spacing, clearance, positions[placed], radii[placed],
                              angle0, offset0)
            if len(lab) >= len(group):
                break
        if len(lab) < len(group):
            raise SceneError(
                f"species: the balls cannot fit: {len(group)} balls of radius up to {r_max:.4g} m need "
                f"{len(group)} sites of the placement lattice (spacing {spacing} r), only {len(lab)} are free in the "
                f"chamber{' beside the larger balls' if placed.any() else ''}; lower count or fill "
                f"(to about {len(lab) / len(group):.0%} of it)")
        height = -(lab @ down) + 1e-9 * rng.random(len(lab))
        chosen = lab[np.argsort(height)[:len(group)]]
        chosen = chosen[rng.permutation(len(group))]
        # jitter of length <= jitter r_max: sites clear surfaces by clearance r_max and each other by
        # spacing r_max, so a jittered ball still clears both (a per-axis jitter could reach
        # sqrt(2) times as far and push a ball into the wall)
        turn = rng.uniform(0.0, 2 * math.pi, len(group))
        reach = jitter * size * np.sqrt(rng.uniform(0.0, 1.0, len(group)))
        positions[group] = chosen + reach[:, None] * np.stack([np.cos(turn), np.sin(turn)], axis=1)
        placed[group] = True
    return positions


def placement_capacity(scene: Scene) -> int | None:
    """How many balls random placement can place in ``scene`` at most, if its balls form one size
    class (every radius within 20 % of the largest: one lattice holds them all): the free sites of
    the tightest of :data:`LATTICES` sized for the largest radius the species allow. None for
    several size classes (placement then says how many fit when it runs) or explicit balls."""
    if scene.initial.balls or scene.chamber.shape == "open":
        return None
    r_max, r_min = scene.max_radius, scene.min_radius
    if r_min < 0.8 * r_max:
        return None
    spacing, clearance, _ = LATTICES[-1]
    geom = scene_geometry(scene)
    sites = _free_sites(scene, geom, r_max, spacing, clearance, np.zeros((0, 2)), np.zeros(0),
                        float(scene.motion.angle(0.0)), scene.motion.offset(0.0))
    return len(sites)


def _free_sites(scene: Scene, geom: ChamberGeometry, r_max: float, spacing: float, clearance: float,
                others: np.ndarray, other_radii: np.ndarray, angle0: float, offset0: np.ndarray) -> np.ndarray:
    """Lab-frame sites (P, 2) [m] of a lattice of ``spacing`` r_max inside the chamber, ``clearance``
    r_max from every surface and rigid part and ``clearance`` (r_max + r) from each ball already placed."""
    sites = _lattice(scene.chamber.radius, spacing * r_max)
    sites = sites[geom.inside(sites)]
    sites = sites[geom.nearest(sites)[0] >= clearance * r_max]
    lab = to_lab_frame(sites, angle0, offset0)
    lab = lab[part_clearance(scene, lab, 2.0 * r_max) >= clearance * r_max]  # never inside a rigid part
    if len(others) and len(lab):
        from scipy.spatial import cKDTree

        reach = clearance * (r_max + float(other_radii.max()))
        near = cKDTree(others).query_ball_point(lab, reach * (1 + 1e-9))
        free = np.ones(len(lab), dtype=bool)
        for k, js in enumerate(near):
            if js:
                d = lab[k] - others[js]
                free[k] = bool(np.all(np.sqrt(d[:, 0] * d[:, 0] + d[:, 1] * d[:, 1]) >= clearance * (r_max + other_radii[js])))
        lab = lab[free]
    return lab


def _lattice(reach: float, spacing: float) -> np.ndarray:
    """Hexagonal lattice sites (P, 2) covering [-reach, reach]^2."""
    ny = int(2 * reach / (spacing * math.sqrt(3) / 2)) + 2
    nx = int(2 * reach / spacing) + 2
    j, i = np.meshgrid(np.arange(ny), np.arange(nx), indexing="ij")
    x = -reach + spacing * (i + 0.5 * (j % 2))
    y = -reach + spacing * math.sqrt(3) / 2 * j
    return np.stack([x.ravel(), y.ravel()], axis=1)
