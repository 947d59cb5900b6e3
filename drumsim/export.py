"""A result for other tools: VTK files for ParaView, tables for pandas and CSV.

**VTK** (:func:`to_vtk`): per frame k, ``balls_k.vtu`` (the balls as points, z = 0, with
``radius`` [m], ``velocity`` [m/s] (3-vector, z = 0), ``spin`` [rad/s], ``angle`` [rad] and
``species``) and ``chamber_k.vtu`` (the chamber's outline in the lab frame at that frame's pose,
one polyline per wall, lifter and part), and one ``.pvd`` collection listing both parts of every
frame with its time. In ParaView: open the .pvd, then Glyph (sphere, scale by ``radius``, factor 2)
on the balls block. Written by pyevtk (``pip install "drumsim[vtk]"``): a small, maintained,
numpy-only writer of VTK's XML formats that also writes the .pvd collection; meshio reads and
writes many mesh formats but has no .pvd time series, and VTK itself is a 100 MB dependency.

**Tables** (:func:`frame_table`, :func:`impact_table`, :func:`ball_table`): columns of numpy
arrays, no dependency; :func:`to_dataframe` makes them pandas DataFrames (``pip install
"drumsim[tables]"``) and :func:`to_csv` writes them with the standard library. Column names are
the Result's field names; units as there (SI).
"""
from __future__ import annotations

import csv
from pathlib import Path

import numpy as np

from .errors import DrumsimError, import_extra
from .geometry import CONTACT_CLASSES, to_lab_frame

TABLES = ("frames", "impacts", "balls")


def frame_table(result) -> dict[str, np.ndarray]:
    """Per-frame scalars, each (F,): time [s], the chamber's pose and velocities, the energies
    [J], chamber work and dissipated energy [J], chamber torque [N m], and, where the run kept the
    histogram, the contacts begun in each frame interval per class (``contacts_ball_wall`` ...)."""
    r = result
    out = {"time": r.times, "chamber_angle": r.chamber_angle, "chamber_offset_x": r.chamber_offset[:, 0],
           "chamber_offset_y": r.chamber_offset[:, 1], "chamber_angular_velocity": r.chamber_angular_velocity,
           "chamber_velocity_x": r.chamber_velocity[:, 0], "chamber_velocity_y": r.chamber_velocity[:, 1],
           "kinetic_energy_translational": r.kinetic_energy_translational,
           "kinetic_energy_rotational": r.kinetic_energy_rotational, "potential_energy": r.potential_energy,
           "elastic_energy": r.elastic_energy, "total_energy": r.total_energy, "chamber_work": r.chamber_work,
           "dissipated_energy": r.dissipated_energy, "chamber_torque": r.chamber_torque}
    hist = r.impact_histogram
    if hist is not None:
        per_class = hist.counts.sum(axis=2)  # (F, 3)
        for code, name in CONTACT_CLASSES.items():
            out[f"contacts_{name.replace('-', '_')}"] = per_class[:, code]
    return out


def impact_table(result) -> dict[str, np.ndarray]:
    """One row per kept impact (M,): time [s], i, j, kind (the class's name), normal_speed [m/s],
    x, y [m] (the contact point, lab frame) and energy [J] (1/2 m* v_n^2)."""
    imp = result.impacts
    return {"time": imp.time, "i": imp.i, "j": imp.j,
            "kind": np.array([CONTACT_CLASSES[int(k)] for k in imp.kind], dtype=object),
            "normal_speed": imp.normal_speed, "x": imp.position[:, 0], "y": imp.position[:, 1],
            "energy": imp.energies(result.masses)}


def ball_table(result) -> dict[str, np.ndarray]:
    """One row per ball and frame (F N,): frame, time [s], ball, species, radius [m], and the
    recorded fields: x, y [m], vx, vy [m/s], angle [rad], spin [rad/s]."""
    r = result
    f, n = r.n_frames, r.n_balls
    out = {"frame": np.repeat(np.arange(f), n), "time": np.repeat(r.times, n), "ball": np.tile(np.arange(n), f),
           "species": np.tile(r.species, f), "radius": np.tile(r.radii, f)}
    if r.positions is not None:
        out["x"], out["y"] = r.positions[..., 0].ravel(), r.positions[..., 1].ravel()
    if r.velocities is not None:
        out["vx"], out["vy"] = r.velocities[..., 0].ravel(), r.velocities[..., 1].ravel()
    if r.angles is not None:
        out["angle"] = np.asarray(r.angles).ravel()
    if r.spins is not None:
        out["spin"] = np.asarray(r.spins).ravel()
    return out


def table(result, what: str = "frames") -> dict[str, np.ndarray]:
    """The table ``what`` ('frames', 'impacts' or 'balls') as columns."""
    makers = {"frames": frame_table, "impacts": impact_table, "balls": ball_table}
    if what not in makers:
        raise DrumsimError(f"table {what!r} is unknown (allowed: {', '.join(TABLES)})")
    return makers[what](result)


def to_dataframe(result, what: str = "frames"):
    """The table ``what`` as a pandas DataFrame."""
    pd = import_extra("pandas", "tables", f"to_dataframe({what!r})")
    return pd.DataFrame(table(result, what))


def to_csv(result, path: str | Path, what: str = "frames") -> Path:
    """Write the table ``what`` as CSV at ``path`` (standard library; floats at full precision)."""
    cols = table(result, what)
    path = Path(path)
    with open(path, "w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(cols)
        for row in zip(*(c.tolist() for c in cols.values())):
            w.writerow(row)
    return path


def to_vtk(result, folder: str | Path, *, name: str = "result", every: int = 1) -> Path:
    """Write every ``every``-th frame as VTK files in ``folder`` (made if missing) and return the
    ``.pvd`` collection's path (``folder/name.pvd``); see the module docstring."""
    hl = import_extra("pyevtk.hl", "vtk", "to_vtk()")
    from pyevtk.vtk import VtkGroup, VtkPolyLine

    if result.positions is None:
        raise DrumsimError("to_vtk: the run kept no positions (FrameRecorder fields); nothing to draw")
    if not (isinstance(every, int) and every >= 1):
        raise DrumsimError(f"to_vtk: every {every!r} must be a whole number >= 1")
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    outline = _outline(result)
    group = VtkGroup(str(folder / name))
    n = result.n_balls
    zeros = np.zeros(n)
    width = max(5, len(str(result.n_frames - 1)))
    for k in range(0, result.n_frames, every):
        p = np.ascontiguousarray(result.positions[k], dtype=float)
        data = {"radius": np.ascontiguousarray(result.radii, dtype=float),
                "species": np.ascontiguousarray(result.species, dtype=np.int32)}
        if result.velocities is not None:
            v = np.asarray(result.velocities[k], dtype=float)
            data["velocity"] = (np.ascontiguousarray(v[:, 0]), np.ascontiguousarray(v[:, 1]), zeros.copy())
        for field in ("spins", "angles"):
            a = getattr(result, field)
            if a is not None:
                data[field[:-1]] = np.ascontiguousarray(a[k], dtype=float)
        balls = hl.pointsToVTK(str(folder / f"balls_{k:0{width}d}"), np.ascontiguousarray(p[:, 0]),
                               np.ascontiguousarray(p[:, 1]), zeros.copy(), data=data)
        group.addFile(balls, sim_time=float(result.times[k]), part="0", name="balls")
        if outline:
            lines = [to_lab_frame(line, float(result.chamber_angle[k]), result.chamber_offset[k]) for line in outline]
            pts = np.concatenate(lines)
            # cells written here, not by hl.polyLinesToVTK: pyevtk 1.7 gives that one a types array
            # of one entry per point instead of per line, which strict readers refuse
            chamber = hl.unstructuredGridToVTK(
                str(folder / f"chamber_{k:0{width}d}"), np.ascontiguousarray(pts[:, 0]),
                np.ascontiguousarray(pts[:, 1]), np.zeros(len(pts)),
                connectivity=np.arange(len(pts), dtype=np.int32),
                offsets=np.cumsum([len(line) for line in lines]).astype(np.int32),
                cell_types=np.full(len(lines), VtkPolyLine.tid, dtype=np.uint8))
            group.addFile(chamber, sim_time=float(result.times[k]), part="1", name="chamber")
    group.save()
    return folder / f"{name}.pvd"


def _outline(result) -> list[np.ndarray]:
    """Polylines (P, 2) [m] of the chamber in its body frame; none without the scene."""
    if "scene" not in result.meta:
        return []
    from .initial import scene_geometry

    return scene_geometry(result.scene).outline()
