"""Hard cases stay numerically stable, or stop loudly saying what helps (issue 17).

One test per case and backend (drumsim/hard_cases.py holds each case's scene, its reason and its
tolerances). A healthy case is judged from the result's own arrays, independently of the run's
health monitor: every value finite, every ball centre inside the chamber's geometry at every frame,
the largest overlap (brute-force pair distances and the geometry's surface distances) below the
case's fraction of the radius, and the energy budget closing (the dissipated energy never falls:
energy is not made). The expensive cases are marked slow and run by comparisons/hard_cases.py,
which prints the table of the closing note.
"""
from __future__ import annotations

import pytest

from drumsim.hard_cases import HARD_CASES, run_hard_case


def _params():
    for case in HARD_CASES:
        for backend in ("hertz", "pymunk"):
            marks = [pytest.mark.slow] if case.slow else []
            yield pytest.param(case, backend, id=f"{case.name}-{backend}", marks=marks)


@pytest.mark.parametrize("case, backend", list(_params()))
def test_hard_case(case, backend):
    """Healthy within the case's tolerances, or stopped / warned as the case expects."""
    result = run_hard_case(case, backend)
    assert result.ok, f"{case.name} on {backend} ({case.reason}): {result.outcome}"
    if backend in case.stops:
        assert result.outcome == "stopped"
    elif result.outcome != "warned":
        assert result.outcome == "healthy"
        assert result.max_overlap <= case.overlap and result.energy_error <= case.energy


@pytest.mark.parametrize("case, backend", [(c, b) for c in HARD_CASES for b in c.remedies])
def test_what_a_stop_advises_helps(case, backend):
    """The options a stop message advises make the case run healthy."""
    import dataclasses

    cured = dataclasses.replace(case, stops={}, options={backend: case.remedies[backend]})
    result = run_hard_case(cured, backend)
    assert result.outcome == "healthy", result.outcome
