"""Sweeps: scene changes by name, the same table on every executor, a store that resumes, maps.

The runs are a tiny round barrel (D = 60 mm, 6 mm media: 25-37 balls) on pymunk for 0.15 s, a
third of a second each; what is checked is the bookkeeping (same rows wherever they ran, nothing
run twice), not the physics, which the other tests check.
"""
from __future__ import annotations

import math
import subprocess
import sys
import warnings

import numpy as np
import pytest

import drumsim
from drumsim import machines, plots, sweeps
from drumsim.errors import BackendError, MissingExtraError, SceneError
from drumsim.motion import STANDARD_GRAVITY, Rotation
from drumsim.sweeps import Sweep, SweepError

GRID = {"critical_percent": [30, 60], "fill": [0.3, 0.45]}
TIMES = ("wall_time", "cpu_time")  # the only columns that may differ between two sweeps


def tiny():
    barrel = machines.RoundBarrel(drum_diameter=0.06, critical_percent=60, fill=0.45, media="ceramic",
                                  media_diameter=0.006)
    return barrel.scene("tiny", duration=0.15, frame_dt=0.01)


def run_tiny(**kw):
    kw.setdefault("executor", "serial")
    kw.setdefault("progress", False)
    return drumsim.sweep(tiny(), GRID, backend="pymunk", **kw)


def same_rows(a: Sweep, b: Sweep) -> None:
    """Equal rows, value for value (NaN equal to NaN), but for the timings."""
    def nan_safe(row):
        return {k: "nan" if isinstance(v, float) and math.isnan(v) else v for k, v in row.items() if k not in TIMES}

    assert len(a.rows) == len(b.rows) == 4
    for ra, rb in zip(a.rows, b.rows):
        assert nan_safe(ra) == nan_safe(rb)
        assert set(ra) == set(rb)


@pytest.fixture(scope="module")
def serial() -> Sweep:
    return run_tiny()


# ---------------------------------------------------------------------------------------------
# Scene changes by name


def test_domain_names_set_the_scene_in_its_stated_units():
    rolling = drumsim.load_scene("rolling")  # its rotation is stated as froude = 0.005
    s = sweeps.vary(rolling, {"critical_percent": 50, "fill_percent": 30})
    d = s.to_dict()
    assert d["motion"]["rotation"] == {"critical_percent": 50}  # the froude it replaces is gone
    assert d["species"][0]["fill_percent"] == 30 and "fill" not in d["species"][0]
    expected = Rotation.from_critical_percent(50, rolling.chamber.radius, rolling.mean_ball_radius,
                                              math.hypot(*rolling.gravity))
    assert s.motion.rotation.omega == expected.omega and s.species[0].fill == 0.3
    assert sweeps.vary(rolling, {"motion.rotation.rpm": 12}).to_dict()["motion"]["rotation"] == {"rpm": 12}
    assert sweeps.vary(rolling, {"species[0].count": 40}).species[0].count == 40
    assert sweeps.vary(rolling, {"species.0.count": 40}) == sweeps.vary(rolling, {"species[0].count": 40})


def test_machine_fields_by_name():
    s = sweeps.vary(tiny(), {"critical_percent": 45, "fill_percent": 40, "media_diameter": 0.005})
    m = s.to_dict()["machine"]
    assert m["critical_percent"] == 45 and m["fill"] == 0.4 and m["media_diameter"] == 0.005
    assert s.machine == machines.RoundBarrel(drum_diameter=0.06, critical_percent=45, fill=0.4, media="ceramic",
                                             media_diameter=0.005)


@pytest.mark.parametrize("name, needles", [
    ("radius", ["ambiguous", "chamber.radius", "species.0.radius"]),
    ("height_of_the_moon", ["not a key", "chamber.radius", "motion.rotation.froude"]),
])
def test_a_name_the_scene_cannot_place_is_refused(name, needles):
    with pytest.raises(SweepError) as e:
        sweeps.vary("rolling", {name: 1.0})
    assert all(n in str(e.value) for n in needles)


def test_a_bad_grid_point_is_refused_before_anything_runs(tmp_path):
    with pytest.raises(SceneError, match=r"sweep point critical_percent = 30, fill = 0.99: .*fill 0.99"):
        drumsim.sweep(tiny(), {"critical_percent": [30], "fill": [0.3, 0.99]}, backend="pymunk",
                      executor="serial", store=tmp_path / "s", progress=False)
    assert not list((tmp_path / "s").glob("runs/*"))
    with pytest.raises(SceneError, match=r"sweep point fill = 0.8: .*cannot fit"):  # valid, but no room to place
        drumsim.sweep(tiny(), {"fill": [0.3, 0.8]}, backend="pymunk", store=tmp_path / "s", progress=False)
    assert not list((tmp_path / "s").glob("runs/*"))
    with pytest.raises(SweepError, match="executor 'gpu' is unknown"):
        drumsim.sweep(tiny(), GRID, backend="pymunk", executor="gpu", progress=False)
    with pytest.raises(SweepError, match="no values"):
        drumsim.sweep(tiny(), {"fill": []}, backend="pymunk", progress=False)


def test_vary_options_parse():
    assert sweeps.parse_vary("critical_fraction=0.1:1.2:12") == (
        "critical_fraction", [0.1, 0.2, 0.3, 0.4, 0.5, 0.6, 0.7, 0.8, 0.9, 1.0, 1.1, 1.2])
    assert sweeps.parse_vary("fill=0.2,0.35,0.5") == ("fill", [0.2, 0.35, 0.5])
    assert sweeps.parse_vary("media=ceramic,plastic") == ("media", ["ceramic", "plastic"])
    assert sweeps.parse_vary("rpm=30") == ("rpm", [30])
    with pytest.raises(SweepError, match="NAME=VALUES"):
        sweeps.parse_vary("fill")


# ---------------------------------------------------------------------------------------------
# Runs, executors, the store


def test_rows_hold_the_variables_as_given_and_the_summary(serial):
    assert serial.variables == ("critical_percent", "fill") and serial.complete
    assert [(r["critical_percent"], r["fill"]) for r in serial.rows] == [(30, 0.3), (30, 0.45), (60, 0.3), (60, 0.45)]
    for r in serial.rows:
        assert r["status"] == "done" and r["backend"] == "pymunk" and r["duration"] == 0.15
        assert r["regime"] in drumsim.metrics.FLOW_REGIMES
        # the summary's own reading of the speed, from the chamber's mean angular velocity
        assert r["critical_percent_measured"] == pytest.approx(r["critical_percent"], rel=1e-3)
        assert r["power_per_kg"] > 0 and r["wall_time"] > 0


def test_processes_give_the_same_table(serial):
    same_rows(serial, run_tiny(executor="processes", workers=2))


def test_a_dask_local_cluster_gives_the_same_table(serial):
    distributed = pytest.importorskip("distributed")  # the test extra installs it
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None) as cl:
        with distributed.Client(cl) as client:
            same_rows(serial, run_tiny(executor=client))


def test_an_interrupted_sweep_resumes_without_redoing_finished_runs(serial, tmp_path, monkeypatch):
    from drumsim.backends.pymunk import PymunkBackend

    advance = PymunkBackend.advance
    calls = {"advance": 0}

    def ctrl_c_in_the_third_run(self, t_end):
        calls["advance"] += 1
        if calls["advance"] == 2 * 16 + 5:  # 16 frames a run: Ctrl-C part-way through run 3
            raise KeyboardInterrupt
        advance(self, t_end)

    monkeypatch.setattr(PymunkBackend, "advance", ctrl_c_in_the_third_run)
    with pytest.warns(UserWarning, match="sweep interrupted: 2 of 4 runs finished"), \
            pytest.warns(UserWarning, match="run interrupted"):
        part = run_tiny(store=tmp_path)
    assert not part.complete and len(part.rows) == 2
    files = sorted((tmp_path / "runs").glob("*.json"))
    assert len(files) == 2  # the interrupted run is not stored
    stamps = {f: f.stat().st_mtime_ns for f in files}
    monkeypatch.setattr(PymunkBackend, "advance", advance)
    executed = []
    real = sweeps.execute
    monkeypatch.setattr(sweeps, "execute", lambda job: executed.append(job.key) or real(job))
    rest = run_tiny(store=tmp_path)
    assert rest.complete and rest.ran == 2 and len(executed) == 2
    assert set(executed).isdisjoint(r["key"] for r in part.rows)
    assert {f: f.stat().st_mtime_ns for f in files} == stamps  # finished runs are never redone
    same_rows(serial, rest)
    executed.clear()
    again = run_tiny(store=tmp_path)
    assert executed == [] and again.ran == 0
    same_rows(serial, again)


def test_the_store_keeps_a_file_per_run_and_an_index(serial, tmp_path):
    sw = run_tiny(store=tmp_path)
    assert len(list((tmp_path / "runs").glob("*.json"))) == 4
    index = (tmp_path / "index.csv").read_text().splitlines()
    assert len(index) == 5 and index[0].startswith("key,critical_percent,fill,seed")
    loaded = drumsim.load_sweep(tmp_path)
    assert loaded.variables == sw.variables
    assert sorted(r["key"] for r in loaded.rows) == sorted(r["key"] for r in sw.rows)


def test_a_failed_run_is_kept_with_its_error_and_tried_again(serial, tmp_path, monkeypatch):
    real_run = drumsim.run

    def failing(scene, **kw):
        if scene.machine.fill == 0.45 and scene.machine.critical_percent == 60:
            raise BackendError("a broken run")
        return real_run(scene, **kw)

    monkeypatch.setattr(drumsim, "run", failing)
    with pytest.warns(UserWarning, match="1 of 4 runs failed.*BackendError: a broken run"):
        sw = run_tiny(store=tmp_path)
    assert [r["status"] for r in sw.rows] == ["done", "done", "done", "error"]
    monkeypatch.setattr(drumsim, "run", real_run)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        again = run_tiny(store=tmp_path)
    assert again.ran == 1
    same_rows(serial, again)


def test_turns_give_each_point_its_own_duration():
    sw = drumsim.sweep(tiny(), {"critical_percent": [30, 60]}, backend="pymunk", turns=0.1, frame_dt=0.005,
                       executor="serial", progress=False)
    for r in sw.rows:
        scene = sweeps.vary(tiny(), {"critical_percent": r["critical_percent"]})
        assert r["duration"] == pytest.approx(0.1 * 2 * math.pi / scene.motion.rotation.omega, rel=1e-12)
        assert r["window_turns"] < 0.1  # the steady window is the run less its start
    with pytest.raises(SweepError, match="not both"):
        drumsim.sweep(tiny(), GRID, duration=1.0, turns=2)


def test_sweep_table_as_a_dataframe_and_csv(serial, tmp_path):
    df = serial.to_dataframe()
    assert list(df.columns) == serial.columns and len(df) == 4
    assert list(df["critical_percent"]) == [30, 30, 60, 60]
    text = serial.to_csv(tmp_path / "t.csv").read_text().splitlines()
    assert text[0].split(",")[:3] == ["key", "critical_percent", "fill"] and len(text) == 5


def test_a_missing_extra_is_named():
    code = ("import sys; sys.modules['pandas'] = None\n"
            "from drumsim.sweeps import Sweep\n"
            "try:\n    Sweep(('x',), [{'x': 1}]).to_dataframe()\n"
            "except Exception as e:\n    print(type(e).__name__, e)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    assert out.startswith("MissingExtraError") and 'pip install "drumsim[tables]"' in out
    assert issubclass(MissingExtraError, ImportError)


def test_cli_sweep_prints_the_table_and_draws_the_map(tmp_path, capsys):
    from drumsim.cli import main
    from drumsim.scene_io import scene_to_toml

    path = tmp_path / "tiny.toml"
    scene_to_toml(tiny(), path)
    store = tmp_path / "store"
    code = main(["sweep", str(path), "--vary", "critical_percent=30,60", "--vary", "fill=0.3", "--backend", "pymunk",
                 "--duration", "0.1", "--executor", "serial", "--store", str(store), "--no-progress",
                 "--plot", "critical_percent:power_per_kg"])
    out = capsys.readouterr().out
    assert code == 0
    assert out.splitlines()[0].split()[:5] == ["critical_percent", "fill", "seed", "status", "regime"]
    assert "2 run now" in out and (store / "regime_map.png").exists()
    assert (store / "power_per_kg_vs_critical_percent.png").exists() and (store / "index.csv").exists()
    assert main(["sweep", str(path), "--vary", "fill=0.99", "--backend", "pymunk", "--store", str(store)]) == 2
    assert "fill 0.99" in capsys.readouterr().err


# ---------------------------------------------------------------------------------------------
# Maps (rows made by hand: the plots read rows, whatever ran them)

R_OVER = 1.1  # R / (R - r) of a made-up drum: Fr = (p / 100)^2 R / (R - r) at p % of critical speed


def made_up(speeds=(10, 20, 40, 80, 120), fills=(0.3, 0.5), seeds=(0,)) -> Sweep:
    rows = []
    for p in speeds:
        for f in fills:
            for s in seeds:
                regime = "rolling" if p < 30 else "cataracting" if p < 100 else "centrifuging"
                rows.append({"key": f"{p}-{f}-{s}", "critical_percent": p, "fill": f, "seed": s, "status": "done",
                             "regime": regime, "froude": (p / 100) ** 2 * R_OVER, "power_per_kg": p * f + s})
    return Sweep(("critical_percent", "fill"), rows)


def test_mellmann_limits_are_drawn_where_the_froude_number_reaches_them():
    fig = made_up().regime_map(mellmann=True)
    ax = fig.axes[0]
    dashed = [ln for ln in ax.lines if ln.get_linestyle() == "--"]
    expected = {lv: 100 * math.sqrt(lv / R_OVER) for lv in plots.mellmann_limits()
                if 0.01 * R_OVER <= lv <= 1.44 * R_OVER}
    assert sorted(expected) == [0.1, 1.0]  # Fr 0.011 .. 1.58 spans the cataracting limits only
    found = sorted(float(ln.get_xdata()[1]) for ln in dashed)
    assert found == pytest.approx(sorted(expected.values()), rel=1e-12)  # log-log interpolation is exact for Fr ~ p^2
    assert {t.get_text() for t in ax.get_legend().get_texts()} >= {"rolling", "cataracting", "centrifuging"}


def test_a_map_marks_cells_where_the_seeds_disagree(tmp_path):
    sw = made_up(seeds=(0, 1, 2))
    sw.rows[0]["regime"] = "slumping"
    fig = sw.regime_map(path=tmp_path / "map.png")
    assert "2/3" in [t.get_text() for t in fig.axes[0].texts] and (tmp_path / "map.png").stat().st_size > 0


def test_line_plot_gives_the_seed_mean_and_spread():
    sw = made_up(seeds=(0, 1, 2))
    fig = sw.plot("critical_percent", "power_per_kg")
    ax = fig.axes[0]
    assert len(ax.containers) == 2  # a line per fill
    line = ax.containers[0].lines[0]
    f = 0.3
    assert np.allclose(line.get_ydata(), [p * f + 1 for p in (10, 20, 40, 80, 120)])  # mean of seeds 0, 1, 2
    bars = ax.containers[0].lines[2][0].get_segments()
    assert np.allclose([seg[1][1] - seg[0][1] for seg in bars], 2 * np.std([0, 1, 2], ddof=1))


def test_froude_crossings_need_a_rising_froude_number():
    assert plots.froude_crossings(np.array([1.0, 2.0]), np.array([0.4, 0.1]), [0.2]) == {}
    assert plots.froude_crossings(np.array([1.0, 4.0]), np.array([0.01, 0.16]), [0.04, 1.0]) == \
        pytest.approx({0.04: 2.0})


def test_percent_critical_and_froude_relate_as_the_made_up_rows_assume():
    # the round barrel preset turns at p % of sqrt(g / (R - r)), g the standard gravity
    s = sweeps.vary(tiny(), {"critical_percent": 50})
    R, r = s.chamber.radius, s.mean_ball_radius
    fr = s.motion.rotation.omega ** 2 * R / STANDARD_GRAVITY
    assert fr == pytest.approx(0.25 * R / (R - r), rel=1e-12)
