"""GIF export of a :class:`~drumsim.result.Result`: the chamber, its lifters and parts, and the balls.

Reads a Result only (live, loaded with :func:`drumsim.load_result`, from either backend). Each
frame shows the chamber outline moved to the lab frame at that frame's pose, every ball as a filled
disc of its true radius (coloured by species, or by speed with a colour bar), a tick and dot fixed
on the wall so the chamber's rotation can be seen, and the simulated time.

Why not matplotlib: one ``Circle`` patch per ball draws ~1-3 frames/s at N = 2000 (see
``comparisons/bench_render.py``). Here discs are rasterised with numpy: for every ball, the
pixels of its bounding box get the coverage ``clip(r + 1/2 - d, 0, 1)`` (d: distance from the
pixel centre to the ball centre, all in pixels), which anti-aliases the edge; coverages are summed
per pixel with ``np.bincount``. Lines and text are drawn with Pillow. Frames are
mapped to one fixed 256-colour palette through a 32^3 lookup table (no per-frame quantisation, no
flicker) and written by imageio's pillow plugin.

Pixel coordinates: x to the right, y down, pixel (row i, column j) covers [j, j+1) x [i, i+1).
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import Sequence

import numpy as np

from .errors import DrumsimError

#: Empty border round the scene, as a fraction of the scene's extent on each side.
MARGIN = 0.06
#: Species colours (RGB), cycled when a scene has more species: the tab10 qualitative set.
SPECIES_COLORS = np.array([
    (31, 119, 180), (255, 127, 14), (44, 160, 44), (214, 39, 40), (148, 103, 189),
    (140, 86, 75), (227, 119, 194), (127, 127, 127), (188, 189, 34), (23, 190, 207)], dtype=np.uint8)
BACKGROUND = (255, 255, 255)
OUTLINE = (40, 40, 40)
OBSTACLE = (160, 160, 160)
MARKER = (220, 20, 60)
TEXT = (0, 0, 0)
#: Number of colours the speed colour map is sampled at (each ball gets the nearest).
SPEED_LEVELS = 48
#: Largest frame rate a GIF shows faithfully: delays are whole centiseconds and most viewers
#: replace delays under 20 ms by 100 ms.
MAX_FPS = 50.0


# ---------------------------------------------------------------------------------------------
# Rasterising


def stamp_discs(background: np.ndarray, centers: np.ndarray, radii: np.ndarray,
                colors: np.ndarray) -> np.ndarray:
    """Anti-aliased filled discs over ``background``.

    background: (H, W, 3) uint8 RGB. centers: (N, 2) [px] (x right, y down). radii: (N,) [px].
    colors: (N, 3) uint8 RGB. Returns a new (H, W, 3) uint8 image. A pixel takes the colour of a
    disc covering it (one covering at least half of it, if any), blended with the background by
    the summed coverage of all discs, capped at 1, so that touching edges stay opaque.
    """
    h, w = background.shape[:2]
    out = background.reshape(h * w, 3).copy()
    if not len(radii):
        return out.reshape(h, w, 3)
    coverage = np.zeros(h * w)  # (H*W,) summed coverage
    owner = np.zeros(h * w, dtype=np.int64)  # (H*W,) index of the disc whose colour a pixel takes
    half = np.ceil(radii + 0.5).astype(np.int64)  # bounding-box half-width [px]
    for k in np.unique(half):  # one vectorised pass per bounding-box size
        sel = np.flatnonzero(half == k)
        _stamp_group(coverage, owner, sel, centers[sel], radii[sel], int(k), h, w)
    hit = np.flatnonzero(coverage)  # blend only the pixels a disc touches
    cover = np.minimum(coverage[hit], 1.0).astype(np.float32)[:, None]
    under = out[hit].astype(np.float32)
    paint = np.asarray(colors, dtype=np.float32)[owner[hit]]
    out[hit] = (under + (paint - under) * cover + 0.5).astype(np.uint8)
    return out.reshape(h, w, 3)


def _stamp_group(coverage: np.ndarray, owner: np.ndarray, ids: np.ndarray, centers: np.ndarray,
                 radii: np.ndarray, k: int, h: int, w: int) -> None:
    """Add the coverage of discs ``ids`` (bounding boxes (2k+1)^2 px) to ``coverage`` (H*W,) and
    mark them in ``owner`` (H*W,)."""
    c = centers.astype(np.float32)
    o = np.arange(-k, k + 1)
    cols = np.floor(c[:, 0]).astype(np.int64)[:, None] + o  # (n, 2k+1)
    rows = np.floor(c[:, 1]).astype(np.int64)[:, None] + o
    dx = (cols + np.float32(0.5) - c[:, 0:1]) ** 2
    dy = (rows + np.float32(0.5) - c[:, 1:2]) ** 2
    d = np.sqrt(dy[:, :, None] + dx[:, None, :])  # (n, rows, cols) [px]
    cover = np.clip(radii.astype(np.float32)[:, None, None] + np.float32(0.5) - d, 0.0, 1.0)
    cover *= ((rows >= 0) & (rows < h))[:, :, None] & ((cols >= 0) & (cols < w))[:, None, :]
    index = (np.clip(rows, 0, h - 1)[:, :, None] * w + np.clip(cols, 0, w - 1)[:, None, :]).ravel()
    cover = cover.ravel()
    coverage += np.bincount(index, cover, minlength=h * w)
    disc = np.repeat(ids, (2 * k + 1) ** 2)
    for hit in (cover > 0.0, cover >= 0.5):  # the fringe first, then the body overwrites it
        owner[index[hit]] = disc[hit]


# ---------------------------------------------------------------------------------------------
# The fixed palette


class _Palette:
    """256 RGB colours and a 32^3 lookup table from RGB to the nearest of them."""

    def __init__(self, ball_colors: np.ndarray):
        base = [BACKGROUND, OUTLINE, OBSTACLE, MARKER, TEXT]
        grey = [(v, v, v) for v in np.linspace(0, 255, 18).round().astype(int)]
        red = [tuple(np.round(a * np.array(MARKER) + (1 - a) * np.array(BACKGROUND)).astype(int))
               for a in (0.33, 0.67)]
        full = [tuple(c) for c in ball_colors.astype(int)]
        blends = [tuple(np.round(a * c + (1 - a) * np.array(BACKGROUND)).astype(int))
                  for c in ball_colors.astype(float) for a in (0.25, 0.5, 0.75)]
        # most important first: where two colours share a lookup cell, the first keeps it exact
        colors = list(dict.fromkeys([tuple(int(v) for v in c) for c in base + full + grey + red + blends]))
        if len(colors) > 256:
            raise DrumsimError(f"render: {len(colors)} palette colours needed, a GIF holds 256")
        # (256, 3); the unused entries get distinct colours too, so that Pillow's GIF writer finds
        # each entry at its own index at once (duplicates send it on a slow search)
        spare = [c for c in ((0, 0, v) for v in range(256)) if c not in set(colors)]
        self.colors = np.array(colors + spare[:256 - len(colors)], dtype=np.uint8)
        cells = (np.indices((32, 32, 32)).reshape(3, -1).T * 8 + 4).astype(np.float32)  # cell centres
        pal = self.colors[:len(colors)].astype(np.float32)
        dist = (cells ** 2).sum(1)[:, None] - 2 * cells @ pal.T + (pal ** 2).sum(1)[None, :]
        self.lut = np.argmin(dist, axis=1).astype(np.uint8)  # (32768,)
        for i in reversed(range(len(colors))):  # palette colours map to themselves, first ones win
            c = colors[i]
            self.lut[(c[0] >> 3) << 10 | (c[1] >> 3) << 5 | (c[2] >> 3)] = i

    def index(self, rgb: np.ndarray) -> np.ndarray:
        """(H, W, 3) uint8 -> (H, W) uint8 palette indices."""
        q = rgb >> 3
        key = (q[..., 0].astype(np.uint16) << 10) | (q[..., 1].astype(np.uint16) << 5) | q[..., 2]
        return self.lut[key]


def _speed_colors() -> np.ndarray:
    """(SPEED_LEVELS, 3) uint8 samples of the viridis colour map, slow to fast."""
    from matplotlib import colormaps

    return (colormaps["viridis"](np.linspace(0.0, 1.0, SPEED_LEVELS))[:, :3] * 255).round().astype(np.uint8)


# ---------------------------------------------------------------------------------------------
# One panel


@dataclass(frozen=True)
class View:
    """World [m] to pixel mapping of one panel: ``px = (x - x0) * scale + u0``, y flipped."""

    center: tuple[float, float]  # [m], world point at the panel's view centre
    scale: float  # [px/m]
    pixel_center: tuple[float, float]  # [px]

    def to_pixels(self, points: np.ndarray) -> np.ndarray:
        """(..., 2) [m] lab frame -> (..., 2) [px] (x right, y down)."""
        p = np.asarray(points, dtype=float)
        x = (p[..., 0] - self.center[0]) * self.scale + self.pixel_center[0]
        y = self.pixel_center[1] - (p[..., 1] - self.center[1]) * self.scale
        return np.stack([x, y], axis=-1)


def _font(size: int):
    from PIL import ImageFont

    try:
        return ImageFont.load_default(size=size)
    except TypeError:  # Pillow without FreeType sizes
        return ImageFont.load_default()


class _Panel:
    """Draws the frames of one result into (H, W, 3) uint8 RGB arrays."""

    def __init__(self, result, size: tuple[int, int], color_by: str, speed_range: tuple[float, float] | None,
                 frames: np.ndarray, label: str | None = None, parts_by: str | None = None):
        from .geometry import _wall_point
        from .initial import scene_geometry

        self.result = result
        self.width, self.height = size
        self.color_by = color_by
        self.label = label
        if "scene" not in result.meta:
            raise DrumsimError("render: result.meta has no 'scene' (the scene's to_dict()); the chamber "
                               "cannot be drawn without it")
        scene = result.scene
        geom = scene_geometry(scene)
        self.outline = geom.outline()  # list of (P, 2) [m], body frame
        self.obstacles = geom.convex  # (K, 3) [m]: cx, cy, R_o, body frame
        self.closed = geom.closed
        if self.closed:
            tip = _wall_point(scene.chamber, 0.0)
            self.marker = np.array([tip, tip * (1.0 + 0.6 * MARGIN)])  # radial tick outside the wall [m]
        else:
            self.marker = None  # a cross at the body-frame origin, drawn in pixels
        self.turret = scene.motion.revolution is not None  # draw the turret axis and arm (planetary barrel)
        self.species_names = [s.name for s in scene.species]
        self.font = _font(max(10, self.height // 36))
        self.bar_width = 0
        if color_by == "speed":
            self.levels = _speed_colors()
            lo, hi = speed_range
            self.speed_lo, self.speed_hi = lo, max(hi, lo + 1e-12)
            self.bar_labels = (f"{self.speed_hi:.3g}", f"{self.speed_lo:.3g}")
            text = max(self.font.getlength(t) for t in (*self.bar_labels, "speed", "m/s"))
            self.bar_width = int(math.ceil(6 + max(8, self.width // 40) + 3 + text + 6))
            if self.bar_width > self.width // 2:
                raise DrumsimError(f"render: size {size!r} is too narrow for the speed colour bar "
                                   f"({self.bar_width} px); give a width >= {2 * self.bar_width} px")
            self.bar = self._colour_bar()
        self.view = self._fit_view(frames)
        if color_by == "species":
            self.levels = SPECIES_COLORS[np.arange(max(len(self.species_names), 1)) % len(SPECIES_COLORS)]
            self.ball_colors = self.levels[np.asarray(result.species) % len(self.levels)]
        self.background = np.empty((self.height, self.width - self.bar_width, 3), dtype=np.uint8)
        self.background[:] = BACKGROUND
        self._init_parts(scene, parts_by)
        self.palette_levels = self.levels if self.part_levels is None else np.concatenate([self.levels,
                                                                                            self.part_levels])

    def _init_parts(self, scene, parts_by: str | None) -> None:
        """Rigid parts (Scene.parts) from the result's part record: outlines, and with ``parts_by``
        ('sliding_work' or 'impact_energy') each perimeter cell's value accumulated up to each frame,
        per unit length (a sharp corner per its part's mean cell length), scaled to the run's largest."""
        self.part_polys, self.part_levels, self.part_cells = [], None, None
        rec = self.result.part_record
        if not scene.parts or rec is None:
            if parts_by is not None:
                raise DrumsimError("render: parts_by needs a result with rigid parts and their part record")
            return
        from .parts import part_outline
        from .plots import _cell_segments

        outlines = [part_outline(p) for p in scene.parts]
        self.part_polys = [o.polyline(8) for o in outlines]
        if parts_by is None:
            return
        if parts_by == "sliding_work":
            per_frame = rec.sliding_work[:, 0, :]
        elif parts_by == "impact_energy":
            rows = self.result.part_contacts.of_kind("media-part")
            per_frame = np.zeros(rec.sliding_work.shape[::2])
            k = np.searchsorted(self.result.times, rows.time).clip(0, len(per_frame) - 1)
            np.add.at(per_frame, (k, rows.cell), rows.energies)
        else:
            raise DrumsimError(f"render: parts_by {parts_by!r} is unknown (allowed: 'sliding_work', 'impact_energy')")
        length = rec.cell_length.copy()
        for p in range(len(outlines)):
            mine = rec.cell_part == p
            length[mine & (length <= 0)] = np.mean(length[mine & (length > 0)]) if (mine & (length > 0)).any() else 1.0
        acc = np.cumsum(per_frame, axis=0) / length[None, :]
        top = float(acc[-1].max()) if acc.size and acc[-1].max() > 0 else 1.0
        self.part_levels = _speed_colors()
        self.part_value = np.clip(acc / top, 0.0, 1.0)  # (F, C)
        self.part_cells = [_cell_segments(o, rec.cell_s0[rec.cell_part == p], rec.cell_length[rec.cell_part == p], 2)
                           for p, o in enumerate(outlines)]

    def _draw_parts(self, d, k: int, lw: int) -> None:
        from .geometry import to_lab_frame

        rec, view = self.result.part_record, self.view
        start = 0
        for p, poly in enumerate(self.part_polys):
            angle, pos = float(rec.angles[k, p]), rec.positions[k, p]
            if not np.all(np.isfinite(pos)):
                continue
            px = view.to_pixels(to_lab_frame(poly, angle, pos))
            d.polygon([tuple(q) for q in px], fill=OBSTACLE, outline=OUTLINE)
            if self.part_cells is None:
                continue
            cells = self.part_cells[p]
            level = np.round(self.part_value[k, start:start + len(cells)] * (SPEED_LEVELS - 1)).astype(int)
            for seg, lev in zip(cells, level):
                q = view.to_pixels(to_lab_frame(seg, angle, pos))
                color = tuple(int(v) for v in self.part_levels[lev])
                if np.allclose(q[0], q[-1]):  # a sharp corner: a dot
                    d.ellipse([q[0][0] - 2 * lw, q[0][1] - 2 * lw, q[0][0] + 2 * lw, q[0][1] + 2 * lw], fill=color)
                else:
                    d.line([tuple(x) for x in q], fill=color, width=3 * lw)
            start += len(cells)

    def _fit_view(self, frames: np.ndarray) -> View:
        """The smallest view holding the chamber outline at every drawn frame (and, in an open
        chamber, every ball), plus MARGIN on each side."""
        from .geometry import to_lab_frame

        r = self.result
        sample = frames[np.unique(np.linspace(0, len(frames) - 1, min(len(frames), 64)).round().astype(int))]
        pts = [np.zeros((1, 2)) if self.turret else np.zeros((0, 2))]  # the turret axis is the lab origin
        for k in sample:
            pts += [to_lab_frame(line, float(r.chamber_angle[k]), r.chamber_offset[k]) for line in self.outline]
        lo, hi = np.full(2, np.inf), np.full(2, -np.inf)
        allpts = np.concatenate(pts)
        if len(allpts):
            lo, hi = allpts.min(0), allpts.max(0)
        if not self.closed and r.n_balls:
            pos = r.positions[frames]  # (F', N, 2) [m]
            lo = np.minimum(lo, (pos - r.radii[None, :, None]).min(axis=(0, 1)))
            hi = np.maximum(hi, (pos + r.radii[None, :, None]).max(axis=(0, 1)))
        if not np.all(np.isfinite(lo)):  # nothing to frame: a 0.2 m square round the origin
            lo, hi = np.full(2, -0.1), np.full(2, 0.1)
        extent = np.maximum(hi - lo, 1e-6)  # [m]
        view_w = self.width - self.bar_width
        scale = min(view_w / extent[0], self.height / extent[1]) / (1.0 + 2.0 * MARGIN)
        return View(center=tuple(0.5 * (lo + hi)), scale=float(scale),
                    pixel_center=(0.5 * view_w, 0.5 * self.height))

    def _colour_bar(self) -> np.ndarray:
        """(H, bar_width, 3) uint8: the speed colour map with its range in m/s."""
        from PIL import Image, ImageDraw

        h, bw = self.height, self.bar_width
        img = Image.new("RGB", (bw, h), BACKGROUND)
        top, bottom = int(0.12 * h), int(0.88 * h)
        level = ((bottom - 1 - np.arange(top, bottom)) / max(bottom - top - 1, 1) * (SPEED_LEVELS - 1)).round()
        strip = self.levels[level.astype(int)]  # (rows, 3)
        arr = np.asarray(img).copy()
        x0, x1 = 6, 6 + max(8, self.width // 40)
        arr[top:bottom, x0:x1] = strip[:, None, :]
        img = Image.fromarray(arr)
        draw = ImageDraw.Draw(img)
        draw.rectangle([x0 - 1, top - 1, x1, bottom], outline=OUTLINE)
        draw.text((x1 + 3, top), self.bar_labels[0], fill=TEXT, font=self.font, anchor="lm")
        draw.text((x1 + 3, bottom - 1), self.bar_labels[1], fill=TEXT, font=self.font, anchor="lm")
        draw.text((x0, top - 6), "speed", fill=TEXT, font=self.font, anchor="lb")
        draw.text((x0, bottom + 6), "m/s", fill=TEXT, font=self.font, anchor="lt")
        return np.asarray(img)

    def ball_colors_at(self, k: int) -> np.ndarray:
        """(N, 3) uint8 colours of the balls in frame k."""
        if self.color_by == "species":
            return self.ball_colors
        speed = np.hypot(self.result.velocities[k, :, 0], self.result.velocities[k, :, 1])  # (N,) [m/s]
        frac = np.clip((speed - self.speed_lo) / (self.speed_hi - self.speed_lo), 0.0, 1.0)
        return self.levels[np.round(frac * (SPEED_LEVELS - 1)).astype(int)]

    def draw(self, k: int) -> np.ndarray:
        """Frame k as (H, W, 3) uint8 RGB."""
        from PIL import Image, ImageDraw

        from .geometry import to_lab_frame

        r, view = self.result, self.view
        angle, offset = float(r.chamber_angle[k]), r.chamber_offset[k]
        centers = [view.to_pixels(r.positions[k])]
        radii = [r.radii * view.scale]
        colors = [self.ball_colors_at(k)]
        if len(self.obstacles):  # round parts: filled discs, same rasteriser
            centers.append(view.to_pixels(to_lab_frame(self.obstacles[:, :2], angle, offset)))
            radii.append(self.obstacles[:, 2] * view.scale)
            colors.append(np.tile(np.array(OBSTACLE, dtype=np.uint8), (len(self.obstacles), 1)))
        rgb = stamp_discs(self.background, np.concatenate(centers), np.concatenate(radii),
                          np.concatenate(colors))
        img = Image.fromarray(rgb)
        d = ImageDraw.Draw(img)
        lw = max(1, round(self.height / 240))
        if self.part_polys:
            self._draw_parts(d, k, lw)
        for line in self.outline:
            px = view.to_pixels(to_lab_frame(line, angle, offset))
            d.line([tuple(p) for p in px], fill=OUTLINE, width=lw, joint="curve")
        dot = max(2, round(self.height / 160))
        if self.turret:  # the arm from the turret axis (lab origin) to the chamber's centre
            o, c = view.to_pixels(np.array([[0.0, 0.0], offset]))
            d.line([tuple(o), tuple(c)], fill=OUTLINE, width=lw)
            d.ellipse([o[0] - dot, o[1] - dot, o[0] + dot, o[1] + dot], fill=OUTLINE)
        if self.marker is not None:
            a, b = view.to_pixels(to_lab_frame(self.marker, angle, offset))
            d.line([tuple(a), tuple(b)], fill=MARKER, width=lw + 1)
            d.ellipse([b[0] - dot, b[1] - dot, b[0] + dot, b[1] + dot], fill=MARKER)
        else:
            arm = 4 * dot / view.scale  # [m]
            c, x, y = view.to_pixels(to_lab_frame(np.array([[0, 0], [2 * arm, 0], [0, arm]]), angle, offset))
            d.line([tuple(c), tuple(x)], fill=MARKER, width=lw)
            d.line([tuple(c), tuple(y)], fill=MARKER, width=lw)
        pad = max(3, self.height // 80)
        d.text((pad, pad), f"t = {r.times[k]:.3f} s", fill=TEXT, font=self.font)
        if self.label:
            d.text((img.width // 2, pad), self.label, fill=TEXT, font=self.font, anchor="mt")
        if self.color_by == "species":
            self._legend(d, img.width - pad, pad)
        out = np.asarray(img)
        if self.bar_width:
            out = np.concatenate([out, self.bar], axis=1)
        return out

    def _legend(self, d, right: int, top: int) -> None:
        step = self.font.size + 4 if hasattr(self.font, "size") else 14
        rad = max(3, step // 3)
        for s, name in enumerate(self.species_names):
            y = top + s * step + step // 2
            d.text((right - 2 * rad - 4, y), name, fill=TEXT, font=self.font, anchor="rm")
            c = tuple(int(v) for v in self.levels[s % len(self.levels)])
            d.ellipse([right - 2 * rad, y - rad, right, y + rad], fill=c)


# ---------------------------------------------------------------------------------------------
# Exports


def _check(fps: float, size: Sequence[int], every: int, color_by: str, max_frames: int | None) -> tuple[int, int]:
    if color_by not in ("species", "speed"):
        raise DrumsimError(f"render: color_by {color_by!r} is unknown (allowed: 'species', 'speed')")
    if not (0.0 < fps <= MAX_FPS):
        raise DrumsimError(f"render: fps {fps} must be in (0, {MAX_FPS:g}]: GIF delays are whole "
                           "centiseconds and viewers slow down delays under 20 ms")
    try:
        w, h = (int(v) for v in size)
    except (TypeError, ValueError):
        raise DrumsimError(f"render: size {size!r} must be (width, height) in pixels") from None
    if w < 64 or h < 64:
        raise DrumsimError(f"render: size {size!r} must be at least 64 x 64 pixels")
    if int(every) != every or every < 1:
        raise DrumsimError(f"render: every {every} must be a whole number >= 1 (frame stride)")
    if max_frames is not None and (int(max_frames) != max_frames or max_frames < 1):
        raise DrumsimError(f"render: max_frames {max_frames} must be a whole number >= 1 or None")
    return w, h


def _speed_range(results, frames_of, speed_range) -> tuple[float, float]:
    """[lo, hi] m/s of the colour map: given, or 0 to the 99th percentile of the drawn speeds (so
    that one stray fast ball does not wash out the rest; faster balls get the top colour), over
    at most 200 of the drawn frames per result."""
    if speed_range is not None:
        lo, hi = (float(v) for v in speed_range)
        if not hi > lo:
            raise DrumsimError(f"render: speed_range {speed_range!r} must be (low, high) m/s with low < high")
        return lo, hi
    sample = [f[np.unique(np.linspace(0, len(f) - 1, min(len(f), 200)).round().astype(int))] for f in frames_of]
    speeds = [np.hypot(r.velocities[f, :, 0], r.velocities[f, :, 1]).ravel() for r, f in zip(results, sample)]
    speeds = np.concatenate(speeds) if speeds else np.zeros(0)
    hi = float(np.percentile(speeds, 99.0)) if speeds.size else 0.0
    return 0.0, hi if hi > 0 else 1.0


def _frames(result, every: int, max_frames: int | None) -> np.ndarray:
    frames = np.arange(0, result.n_frames, int(every))
    if max_frames is not None:
        frames = frames[:int(max_frames)]
    if not len(frames):
        raise DrumsimError("render: the result has no frames")
    return frames


def _write_gif(path: Path, indexed, palette: _Palette, fps: float, n: int, progress) -> Path:
    """Write (H, W) uint8 palette frames from the iterable ``indexed`` as a looping GIF."""
    import imageio.v3 as iio

    from .progress import progress_bar, watched

    bar = progress_bar(watched() and n > 50 if progress is None else progress, n, unit="frame", desc="gif")
    path = Path(path)
    with iio.imopen(path, "w", plugin="pillow", extension=".gif") as file:
        for frame in indexed:  # imageio keeps the frames (H * W bytes each) until the file closes
            # mode "L" + palette: Pillow writes the indices as they are (mode "P" would have it
            # search the palette for every entry, ~25 ms a frame)
            file.write(frame[None], mode="L", is_batch=True, palette=palette.colors.tobytes(),
                       duration=1000.0 / fps, loop=0, optimize=False)
            if bar is not None:
                bar.update(1)
    if bar is not None:
        bar.close()
    return path


def render_frame(result, k: int = -1, *, color_by: str = "species", size: tuple[int, int] = (480, 480),
                 speed_range: tuple[float, float] | None = None, parts_by: str | None = None) -> np.ndarray:
    """Frame ``k`` of ``result`` (default: the last; negative counts from the end) as an (H, W, 3)
    uint8 RGB array, drawn as in a GIF, e.g. to save as a PNG or show with ``imshow``."""
    w, h = _check(25.0, size, 1, color_by, None)
    if not result.n_frames:
        raise DrumsimError("render: the result has no frames")
    if result.positions is None:
        raise DrumsimError("render: the run kept no positions (FrameRecorder fields); nothing to draw")
    if not -result.n_frames <= int(k) < result.n_frames:
        raise DrumsimError(f"render: frame {k} is not in the result's {result.n_frames} frames "
                           f"(allowed: {-result.n_frames} to {result.n_frames - 1})")
    k = int(k) % result.n_frames
    frames = np.arange(result.n_frames)
    rng = _speed_range([result], [frames], speed_range) if color_by == "speed" else None
    return _Panel(result, (w, h), color_by, rng, frames, parts_by=parts_by).draw(k)


def frame_png(result, k: int = -1, *, size: tuple[int, int] = (360, 360), **kwargs) -> bytes:
    """Frame ``k`` as PNG bytes (:func:`render_frame`; ``kwargs`` go there): a notebook's inline
    picture of a Result."""
    import io

    from PIL import Image

    buf = io.BytesIO()
    Image.fromarray(render_frame(result, k, size=size, **kwargs)).save(buf, format="PNG")
    return buf.getvalue()


def frame_html(result, k: int = -1, *, size: tuple[int, int] = (360, 360)) -> str:
    """A notebook's inline view of a Result: its summary beside frame ``k`` (embedded PNG); the
    summary alone where the frame cannot be drawn (no positions, no scene)."""
    import base64
    import html

    text = f"<pre style='margin:0'>{html.escape(result.summary())}</pre>"
    try:
        png = base64.b64encode(frame_png(result, k, size=size)).decode("ascii")
    except DrumsimError:
        return f"<div>{text}</div>"
    return (f"<div style='display:flex;gap:1em;align-items:flex-start'><img src='data:image/png;base64,{png}' "
            f"alt='frame {k}' width='{size[0]}' height='{size[1]}'/>{text}</div>")


def export_gif(result, path: str | Path, *, color_by: str = "species", fps: float = 25.0,
               size: tuple[int, int] = (480, 480), every: int = 1, max_frames: int | None = None,
               speed_range: tuple[float, float] | None = None, progress: bool | None = None,
               parts_by: str | None = None) -> Path:
    """Write ``result`` as a looping GIF at ``path`` and return the path.

    color_by: 'species' (legend) or 'speed' (colour bar; lab-frame speed, range ``speed_range``
    [m/s], default 0 to the 99th percentile). fps: frames per second the GIF plays at (<= 50;
    GIF delays are whole centiseconds, so e.g. fps 30 plays at 33).
    size: (width, height) [px]. every: draw every ``every``-th recorded frame. max_frames: at most
    this many frames. progress: a progress bar (default: when stderr is a terminal and the GIF is
    long). The GIF plays at real time when ``fps * every * frame_dt == 1``. parts_by:
    'sliding_work' or 'impact_energy' colours each rigid part's outline by what the media have done
    to it so far, per unit length (viridis, scaled to the run's largest).
    """
    w, h = _check(fps, size, every, color_by, max_frames)
    frames = _frames(result, every, max_frames)
    rng = _speed_range([result], [frames], speed_range) if color_by == "speed" else None
    panel = _Panel(result, (w, h), color_by, rng, frames, parts_by=parts_by)
    palette = _Palette(panel.palette_levels)
    return _write_gif(Path(path), (palette.index(panel.draw(int(k))) for k in frames), palette, fps,
                      len(frames), progress)


def export_side_by_side_gif(results: Sequence, path: str | Path, labels: Sequence[str] = ("hertz", "pymunk"), *,
                            color_by: str = "species", fps: float = 25.0, size: tuple[int, int] = (480, 480),
                            every: int = 1, max_frames: int | None = None,
                            speed_range: tuple[float, float] | None = None, progress: bool | None = None) -> Path:
    """Two or more results side by side, each panel ``size`` and labelled, in one GIF of width
    ``len(results) * size[0]``.

    Frames are matched by time: the first result's frames (every ``every``-th, within the time
    all results cover) set the clock, each other panel shows its frame nearest in time. With
    color_by='speed' every panel shares one colour range.
    """
    w, h = _check(fps, size, every, color_by, max_frames)
    results = list(results)
    if len(results) < 1:
        raise DrumsimError("render: export_side_by_side_gif needs at least one result")
    labels = list(labels)
    if len(labels) < len(results):
        labels += [f"result {i}" for i in range(len(labels), len(results))]
    lead = _frames(results[0], every, None)
    end = min(float(r.times[-1]) for r in results)
    tol = 0.5 * float(np.median(np.diff(results[0].times))) if results[0].n_frames > 1 else 0.0
    lead = lead[results[0].times[lead] <= end + tol]
    if max_frames is not None:
        lead = lead[:int(max_frames)]
    if not len(lead):
        raise DrumsimError("render: the results share no time span to show side by side")
    clock = results[0].times[lead]  # (F',) [s]
    frames_of = [lead] + [_nearest(r.times, clock) for r in results[1:]]
    rng = _speed_range(results, frames_of, speed_range) if color_by == "speed" else None
    panels = [_Panel(r, (w, h), color_by, rng, f, label) for r, f, label in zip(results, frames_of, labels)]
    palette = _Palette(panels[0].levels)

    def frames():
        for j in range(len(clock)):
            yield palette.index(np.concatenate([p.draw(int(f[j])) for p, f in zip(panels, frames_of)], axis=1))

    return _write_gif(Path(path), frames(), palette, fps, len(clock), progress)


def _nearest(times: np.ndarray, clock: np.ndarray) -> np.ndarray:
    """(len(clock),) index of the entry of sorted ``times`` nearest to each time of ``clock``."""
    j = np.clip(np.searchsorted(times, clock), 1, max(len(times) - 1, 1))
    j = np.minimum(j, len(times) - 1)
    left = np.maximum(j - 1, 0)
    return np.where(np.abs(times[left] - clock) <= np.abs(times[j] - clock), left, j)
