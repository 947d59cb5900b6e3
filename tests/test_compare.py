"""drumsim.compare on tiny real runs: the report's structure, its files, and a backend against itself."""
from __future__ import annotations

import dataclasses
import json

import pytest

import drumsim
from drumsim.comparison import QUANTITIES, compare


@pytest.fixture(scope="module")
def self_report(tmp_path_factory):
    """pymunk against pymunk (the fast backend twice), two seeds, 0.05 s each after 0.05 s of settling."""
    out = tmp_path_factory.mktemp("cmp")
    scene = drumsim.load_scene("rolling")
    scene = dataclasses.replace(scene, initial=dataclasses.replace(scene.initial, settle_time=0.05))
    return compare(scene, backends=("pymunk", "pymunk"), seeds=(0, 1), duration=0.05, out=out), out


def test_report_structure(self_report):
    report, _ = self_report
    assert report.labels == ("pymunk", "pymunk#2")
    assert [c.name for c in report.comparisons] == [q.name for q in QUANTITIES]
    for c in report.comparisons:
        assert set(c.values) == {"pymunk", "pymunk#2"} and all(len(v) == 2 for v in c.values.values())
        assert c.verdict in ("good enough", "not good enough", "undetermined")
        assert c.tolerance_reason
    assert set(report.regimes) == {"pymunk", "pymunk#2"}
    text = report.summary()
    assert "rolling" in text and "verdict" in text and len(text.splitlines()) == len(QUANTITIES) + 5


def test_files_are_written(self_report):
    report, out = self_report
    for name in ("report.md", "report.json", "metrics.png", "timeseries.png", "impacts.png"):
        assert (out / name).stat().st_size > 0, name
    data = json.loads((out / "report.json").read_text())
    assert data["scene"] == "rolling" and len(data["comparisons"]) == len(QUANTITIES)
    assert "| verdict |" in (out / "report.md").read_text()


def test_a_backend_against_itself_is_good_enough(self_report):
    report, _ = self_report
    # the same backend with the same seeds is deterministic: every defined quantity agrees exactly
    determined = [c for c in report.comparisons if c.verdict != "undetermined"]
    applicable = [c for c in report.comparisons if c.applicable]  # rolling has no parts: theirs do not apply
    assert len(determined) >= len(applicable) // 2  # most quantities are defined even on 0.05 s
    for c in determined:
        assert c.difference == 0.0, c.name
        assert c.good_enough, c.name
    assert "good enough" in report.regime_verdict


def test_compare_refuses_a_single_backend():
    with pytest.raises(drumsim.DrumsimError, match="at least two"):
        compare("rolling", backends=("pymunk",), seeds=(0,), duration=0.05)


def test_compare_is_exported_lazily():
    import subprocess
    import sys

    code = "import sys, drumsim; assert 'matplotlib' not in sys.modules; drumsim.compare; print('ok')"
    assert subprocess.run([sys.executable, "-c", code], capture_output=True, text=True).stdout.strip() == "ok"


def test_drumsim_compare_stays_the_function_after_the_module_is_imported():
    import drumsim.comparison  # noqa: F401  (the CLI imports it this way)

    assert callable(drumsim.compare) and drumsim.compare is drumsim.comparison.compare


def test_setup_strings_parse_and_bad_ones_are_refused():
    from drumsim.comparison import parse_setup

    s = parse_setup("few:pymunk:iterations=2,step_fraction=0.5,solver=fast")
    assert (s.label, s.backend) == ("few", "pymunk")
    assert s.options == {"iterations": 2, "step_fraction": 0.5, "solver": "fast"}
    assert parse_setup("ref:hertz").options == {}
    for bad in ("hertz", ":hertz", "a:pymunk:iterations"):
        with pytest.raises(drumsim.DrumsimError, match="setup"):
            parse_setup(bad)


def test_command_line_compares_two_setups_of_one_backend(tmp_path, capsys):
    from drumsim.cli import main

    scene = drumsim.load_scene("rolling")
    scene = dataclasses.replace(scene, initial=dataclasses.replace(scene.initial, settle_time=0.05))
    path = tmp_path / "rolling.toml"
    scene.to_toml(path)
    code = main(["compare", str(path), "--setup", "ref:pymunk", "--setup", "few:pymunk:iterations=2",
                 "--seeds", "2", "--duration", "0.06", "--start", "0.02", "--frame-dt", "0.01",
                 "--out", str(tmp_path / "cmp")])
    assert code == 0
    text = capsys.readouterr().out
    assert "ref" in text and "few" in text and "verdict" in text
    data = json.loads((tmp_path / "cmp" / "report.json").read_text())
    assert data["labels"] == ["ref", "few"]
    assert data["setups"]["few"] == "`pymunk` with iterations=2"
    assert data["runs"]["few"][0]["window_start"] == pytest.approx(0.02, abs=0.011)
    assert data["command"].startswith("drumsim compare ") and "--setup few:pymunk:iterations=2" in data["command"]


def test_with_contact_values_changes_every_material_and_pair():
    from drumsim.comparison import with_contact_values
    from drumsim.materials import PairOverride

    scene = drumsim.load_scene("part_in_drum")
    names = [m.name for m in scene.materials]
    scene = dataclasses.replace(scene, pairs=(PairOverride((names[0], names[1]), restitution=0.4),))
    changed = with_contact_values(scene, restitution=0.3, friction=lambda mu: 0.5 * mu)
    assert [m.restitution for m in changed.materials] == [0.3] * len(names)
    assert [m.friction for m in changed.materials] == [0.5 * m.friction for m in scene.materials]
    assert changed.pairs[0].restitution == 0.3 and changed.pairs[0].friction is None  # unset stays unset
    with pytest.raises(drumsim.DrumsimError, match="density"):
        with_contact_values(scene, density=1000.0)
