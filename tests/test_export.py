"""Exports and notebooks: VTK files read back by another reader, tables equal to the Result's
arrays, the inline views, Result.plot, and the progress bar's choice in a notebook.

The VTK files are read with meshio (not the library that wrote them) and, for the chamber's
polylines (a cell type meshio does not read), by decoding VTK's appended raw data here.
"""
from __future__ import annotations

import csv
import io
import re
import subprocess
import sys
import xml.etree.ElementTree as ET

import numpy as np
import pytest

import drumsim
from drumsim import export, machines, render
from drumsim.errors import DrumsimError
from drumsim.geometry import CONTACT_CLASSES, to_lab_frame
from drumsim.initial import scene_geometry


@pytest.fixture(scope="module")
def run():
    """A tiny ribbed barrel on pymunk: 0.3 s, 16 frames, impacts kept."""
    barrel = machines.RoundBarrel(drum_diameter=0.06, critical_percent=60, fill=0.45, media="ceramic",
                                  media_diameter=0.006)
    return drumsim.run(barrel.scene("tiny", duration=0.3, frame_dt=0.02), backend="pymunk", progress=False)


# ---------------------------------------------------------------------------------------------
# VTK

_DTYPES = {"Float64": "<f8", "Float32": "<f4", "Int32": "<i4", "Int64": "<i8", "UInt8": "u1"}


def appended_arrays(path) -> dict[str, np.ndarray]:
    """Name -> array of a VTK XML file with raw appended data (UInt64 block sizes)."""
    raw = path.read_bytes()
    head, _, tail = raw.partition(b"<AppendedData")
    data = tail[tail.index(b"_") + 1:]
    out = {}
    for m in re.finditer(rb'<DataArray Name="([^"]+)" NumberOfComponents="(\d+)" type="(\w+)" format="appended" '
                         rb'offset="(\d+)"', head):
        name, comp, kind, offset = m.group(1).decode(), int(m.group(2)), m.group(3).decode(), int(m.group(4))
        size = int(np.frombuffer(data[offset:offset + 8], "<u8")[0])
        a = np.frombuffer(data[offset + 8:offset + 8 + size], _DTYPES[kind])
        out[name] = a.reshape(-1, comp) if comp > 1 else a
    return out


def test_vtk_files_read_back_with_meshio(run, tmp_path):
    meshio = pytest.importorskip("meshio")  # the test extra installs it
    pvd = run.to_vtk(tmp_path / "vtk")
    assert pvd == tmp_path / "vtk" / "result.pvd"
    sets = ET.parse(pvd).getroot().find("Collection").findall("DataSet")
    frames = list(range(run.n_frames))
    balls = [d for d in sets if d.get("part") == "0"]
    chamber = [d for d in sets if d.get("part") == "1"]
    assert len(balls) == len(chamber) == len(frames) == 16
    for k, b, c in zip(frames, balls, chamber):
        assert float(b.get("timestep")) == pytest.approx(run.times[k], rel=1e-15)  # every frame with its time
        assert float(c.get("timestep")) == float(b.get("timestep"))
        mesh = meshio.read(pvd.parent / b.get("file"))
        assert np.array_equal(mesh.points[:, :2], run.positions[k]) and not mesh.points[:, 2].any()
        point = {name: a.reshape(len(a), -1) for name, a in mesh.point_data.items()}  # scalars as (N, 1)
        assert np.array_equal(point["radius"][:, 0], run.radii)
        assert np.array_equal(point["velocity"][:, :2], run.velocities[k]) and not point["velocity"][:, 2].any()
        assert np.array_equal(point["spin"][:, 0], run.spins[k])
        assert np.array_equal(point["species"][:, 0], run.species)
        assert mesh.cells[0].type == "vertex" and len(mesh.cells[0].data) == run.n_balls
        # the chamber: one polyline (VTK type 4) per surface, at this frame's pose
        lines = [to_lab_frame(line, float(run.chamber_angle[k]), run.chamber_offset[k])
                 for line in scene_geometry(run.scene).outline()]
        arrays = appended_arrays(pvd.parent / c.get("file"))
        assert np.array_equal(arrays["points"][:, :2], np.concatenate(lines))
        assert np.array_equal(arrays["offsets"], np.cumsum([len(x) for x in lines]))
        assert np.array_equal(arrays["types"], np.full(len(lines), 4))
        assert len(lines) == 17  # 16 ribs and the wall


def test_vtk_every_other_frame_and_bad_input(run, tmp_path):
    import dataclasses

    pvd = run.to_vtk(tmp_path / "two", name="half", every=2)
    times = [float(d.get("timestep")) for d in ET.parse(pvd).getroot().iter("DataSet") if d.get("part") == "0"]
    assert times == pytest.approx(run.times[::2].tolist(), rel=1e-15)

    with pytest.raises(DrumsimError, match="no positions"):
        export.to_vtk(dataclasses.replace(run, positions=None), tmp_path)
    with pytest.raises(DrumsimError, match="every 0"):
        export.to_vtk(run, tmp_path, every=0)


# ---------------------------------------------------------------------------------------------
# Tables


def test_frame_table_is_the_results_series(run, tmp_path):
    t = export.frame_table(run)
    assert np.array_equal(t["time"], run.times) and np.array_equal(t["chamber_torque"], run.chamber_torque, equal_nan=True)
    assert np.array_equal(t["chamber_offset_y"], run.chamber_offset[:, 1])
    assert np.array_equal(t["total_energy"], run.total_energy, equal_nan=True)
    counts = run.impact_histogram.counts.sum(axis=2)
    assert np.array_equal(t["contacts_ball_wall"], counts[:, 1]) and t["contacts_ball_wall"].sum() > 0
    df = run.to_dataframe()
    assert list(df.columns) == list(t) and len(df) == run.n_frames
    rows = list(csv.reader(io.StringIO(run.to_csv(tmp_path / "f.csv").read_text())))
    assert rows[0] == list(t) and len(rows) == run.n_frames + 1
    back = np.array([[float(v) for v in r] for r in rows[1:]])
    assert np.array_equal(back[:, 0], run.times)  # full precision
    assert np.array_equal(back[:, list(t).index("kinetic_energy_rotational")], run.kinetic_energy_rotational)


def test_impact_table_rows_are_the_impacts(run):
    imp = run.impacts
    assert len(imp) > 0
    df = run.to_dataframe("impacts")
    assert len(df) == len(imp) and np.array_equal(df["normal_speed"], imp.normal_speed)
    assert list(df["kind"]) == [CONTACT_CLASSES[int(k)] for k in imp.kind]
    assert np.array_equal(df["x"], imp.position[:, 0]) and np.allclose(df["energy"], imp.energies(run.masses))


def test_ball_table_is_long_form(run):
    t = export.ball_table(run)
    f, n = run.n_frames, run.n_balls
    assert len(t["x"]) == f * n
    k, i = 5, 7
    row = k * n + i
    assert (t["frame"][row], t["ball"][row]) == (k, i)
    assert (t["x"][row], t["vy"][row], t["spin"][row]) == (run.positions[k, i, 0], run.velocities[k, i, 1],
                                                           run.spins[k, i])
    with pytest.raises(DrumsimError, match="allowed: frames, impacts, balls"):
        export.table(run, "contacts")


# ---------------------------------------------------------------------------------------------
# Notebooks


def test_render_frame_is_public_and_counts_from_the_end(run):
    assert drumsim.render_frame is render.render_frame
    last = drumsim.render_frame(run, size=(120, 100))
    assert last.shape == (100, 120, 3) and last.dtype == np.uint8
    assert np.array_equal(last, drumsim.render_frame(run, run.n_frames - 1, size=(120, 100)))
    with pytest.raises(DrumsimError, match="frame 99 is not in"):
        drumsim.render_frame(run, 99)


def test_inline_views(run):
    from PIL import Image

    png = run._repr_png_()
    assert np.array_equal(np.asarray(Image.open(io.BytesIO(png)).convert("RGB")),
                          render.render_frame(run, -1, size=(360, 360)))
    html = run._repr_html_()
    assert "data:image/png;base64," in html and "regime" in html and "&lt;" not in run.summary()
    import dataclasses

    bare = dataclasses.replace(run, positions=None)
    assert bare._repr_png_() is None and "<img" not in bare._repr_html_()


def test_result_plot_shows_energies_angle_and_regime(run, tmp_path):
    fig = run.plot(tmp_path / "r.png")
    titles = [ax.get_title() for ax in fig.axes]
    assert titles[0] == "energies" and "angle of repose" in titles[1]
    assert titles[2].startswith(f"regime: {drumsim.metrics.flow_regime(run).regime}")
    assert (tmp_path / "r.png").stat().st_size > 0


NOTEBOOK = """
import sys, types
import IPython  # noqa: F401  (a kernel has it loaded)
sys.modules["ipykernel.zmqshell"] = types.ModuleType("ipykernel.zmqshell")  # what tqdm.auto looks for
from tqdm.notebook import tqdm as notebook_bar
from drumsim.progress import watched
run_bar = sys.modules["drumsim.run"]._progress_bar
bar = run_bar(None, 1.0, 0.0)
print("watched", watched(), "notebook", isinstance(bar, notebook_bar), "off", run_bar(False, 1.0, 0.0))
bar.close()
"""


def test_the_notebook_bar_is_chosen_in_a_notebook_and_off_when_asked():
    pytest.importorskip("ipywidgets")  # tqdm's notebook bar needs it; the test extra installs it
    out = subprocess.run([sys.executable, "-c", NOTEBOOK], capture_output=True, text=True, check=True).stdout
    assert out.strip().splitlines()[-1] == "watched True notebook True off None"
    # outside a notebook, with stderr not a terminal: no bar unless asked
    code = ("from tqdm.notebook import tqdm as notebook_bar\n"
            "from drumsim.progress import progress_bar\n"
            "print(progress_bar(None, 1), isinstance(progress_bar(True, 1), notebook_bar))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    assert out.split() == ["None", "False"]
