"""The Hertz kernels' plumbing: effects compiled in or out, each specialisation cached on disk."""
from __future__ import annotations

import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]

# every specialisation a drum run uses: friction and rolling on or off, contact forces recorded or not
WARM = """
import dataclasses, drumsim
from drumsim.backends import hertz_kernels as k
s = drumsim.load_scene("wall_impact")
for effects, opts in ((("contact",), None), (("contact", "friction"), {"record_contact_forces": True}),
                      (("contact", "friction", "rolling"), None)):
    drumsim.run(dataclasses.replace(s, effects=effects), duration=2e-5, frame_dt=2e-5, progress=False, options=opts)
stats = k.run_steps.stats
print(sum(stats.cache_misses.values()), sum(stats.cache_hits.values()), len(k.run_steps.signatures))
"""


def test_specialised_kernels_load_from_the_disk_cache():
    """A fresh process finds each specialisation it needs on disk: nothing is compiled again."""
    exec(compile(WARM.replace("print(", "_ = ("), "<warm>", "exec"), {})  # compiled (or loaded) and cached here
    out = subprocess.run([sys.executable, "-c", WARM], cwd=ROOT, capture_output=True, text=True, check=True,
                         env={"PYTHONPATH": str(ROOT), "PATH": "/usr/bin:/bin"})
    misses, hits, signatures = map(int, out.stdout.split()[-3:])
    assert signatures == 3  # three specialisations of run_steps: the effects are part of the type
    assert (misses, hits) == (0, 3)



def test_cached_kernels_are_dropped_when_a_law_they_call_changes(tmp_path):
    """numba checks only the cached function's own file; drumsim hashes every kernel source, so an
    edit to an effect law (another file) removes the cached machine code (compiled.drop_stale_kernel_caches)."""
    from drumsim.backends.compiled import drop_stale_kernel_caches

    for rel in ("backends/kernels.py", "effects/law.py", "geometry.py"):
        (tmp_path / rel).parent.mkdir(exist_ok=True)
        (tmp_path / rel).write_text("x = 1\n")
    caches = [tmp_path / "backends/__pycache__/kernels.f-1.py311.nbi", tmp_path / "__pycache__/geometry.g-2.py311.1.nbc"]
    for c in caches:
        c.parent.mkdir(exist_ok=True)
        c.write_bytes(b"stale")
    assert drop_stale_kernel_caches(tmp_path) and not any(c.exists() for c in caches)
    caches[0].write_bytes(b"fresh")  # compiled from the sources as they are now
    assert not drop_stale_kernel_caches(tmp_path) and caches[0].exists()
    (tmp_path / "effects/law.py").write_text("x = 2\n")  # a law the kernel calls changes
    assert drop_stale_kernel_caches(tmp_path) and not caches[0].exists()
