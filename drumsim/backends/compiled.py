"""numba copies of the shared physics and geometry, for the backends' compiled kernels.

Nothing here is new physics: each law is the plain function in :mod:`drumsim.effects` or
:mod:`drumsim.geometry`, compiled once so that ``hertz_kernels`` and ``pymunk_kernels`` call the
same code. Importing this module imports numba; the backends do so only when they are built.

Surfaces are numbered as in :class:`drumsim.geometry.ChamberGeometry`: the S segments
``seg`` (S, 4) [m], then the C concave circles ``conc`` (C, 3) (cx, cy, radius) [m], then the K
convex circles ``conv`` (K, 3), all in the chamber's body frame.
"""
from __future__ import annotations

import hashlib
import math
import time
import types as pytypes
from pathlib import Path

import numpy as np
from numba import njit, types
from numba.extending import intrinsic

from .. import geometry
from ..effects import contact, drag, electrostatic, friction, magnetic, rolling

def drop_stale_kernel_caches(package: Path = Path(__file__).resolve().parent.parent) -> bool:
    """Delete drumsim's cached machine code if any source the kernels are compiled from changed.

    numba keys a cached function on its own file's timestamp only, so an edit to a law it calls in
    another module (``effects``, ``geometry``) left the old code in use: a checkout's cached contact
    kernel ran a superseded tangential force, 8 % slower and a round-off apart from a fresh compile.
    The sources (``backends/``, ``effects/``, ``geometry.py``) are hashed together; when the hash
    differs from the one kept beside the cache, the cache files are removed and compile afresh.
    Only the caches in the source tree (numba's default); returns whether any were removed."""
    sources = sorted([*package.glob("backends/*.py"), *package.glob("effects/*.py"), package / "geometry.py"])
    digest = hashlib.sha256(b"".join(p.name.encode() + p.read_bytes() for p in sources)).hexdigest()
    stamp = package / "backends" / "__pycache__" / "kernel_sources.sha256"
    try:
        if stamp.exists() and stamp.read_text() == digest:
            return False
        removed = False
        for folder in {p.parent / "__pycache__" for p in sources}:
            for f in [*folder.glob("*.nbi"), *folder.glob("*.nbc")]:
                f.unlink(missing_ok=True)
                removed = True
        stamp.parent.mkdir(exist_ok=True)
        stamp.write_text(digest)
        return removed
    except OSError:  # a read-only install: numba caches elsewhere, nothing to drop here
        return False


drop_stale_kernel_caches()

#: IEEE arithmetic exactly as written (no fastmath: no reordering, the same bits on every run),
#: and numpy's error model: a float division by zero gives inf or nan (which the run's health
#: checks catch as a non-finite state) instead of raising ZeroDivisionError from inside a kernel.
#: Python's model puts a test and an exception exit on every division and every inlined call; without
#: them the same code, bit for bit the same results, ran 1.27x faster (1.19-1.31, 5 interleaved
#: pairs) on the LAMMPS deck's bed at N = 2000 (comparisons/bench_vs_lammps.py's child).
jit = njit(cache=True, fastmath=False, error_model="numpy")
#: for a small function called once per contact with tuples of arrays: inlined into its callers
#: (numba IR), which measured 10-15 % faster at N = 2000 than a call (comparisons/bench_hertz.py)
jit_inline = njit(cache=True, fastmath=False, error_model="numpy", inline="always")
#: for a loop over chunks of balls (``prange``) that numba runs on its threads; compiled only
#: when a run asks for threads (the same source, compiled with :data:`jit`, runs them in turn)
jit_parallel = njit(cache=True, fastmath=False, error_model="numpy", parallel=True)



def jit_calling(law, *compiled):
    """``law`` compiled, with the other laws of its module that it calls resolved to their
    ``compiled`` copies (numba cannot call a plain Python function; the effect modules do not import
    numba, so their functions are compiled here)."""
    scope = dict(law.__globals__)
    scope.update({c.py_func.__name__: c for c in compiled})
    return jit(pytypes.FunctionType(law.__code__, scope, law.__name__, law.__defaults__, law.__closure__))


segment_distance = jit(geometry.segment_distance)
concave_distance = jit(geometry.concave_distance)
convex_distance = jit(geometry.convex_distance)
hertz_normal_force = jit(contact.hertz_normal_force)
hertz_elastic_energy = jit(contact.hertz_elastic_energy)
hertz_stiffness = jit(contact.hertz_stiffness)
damping_coefficient = jit(contact.damping_coefficient)
effective_radius = jit(contact.effective_radius)
restitution_for_damping = jit(contact.restitution_for_damping)
mindlin_coefficient = jit(friction.mindlin_coefficient)
mindlin_stiffness = jit(friction.mindlin_stiffness)
tangential_damping_coefficient = jit(friction.tangential_damping_coefficient)
tangential_damping = jit(friction.tangential_damping)
tangential_force = jit(friction.tangential_force)
rolling_resistance_torque = jit(rolling.rolling_resistance_torque)
hertz_max_overlap = jit(contact.hertz_max_overlap)
reynolds_number = jit(drag.reynolds_number)
drag_factor = jit(drag.drag_factor)
drag_force = jit_calling(drag.drag_force, reynolds_number, drag_factor)
rotational_drag_torque = jit(drag.rotational_drag_torque)
fluid_motion = jit(drag.fluid_motion)
displaced_mass = jit(drag.displaced_mass)
added_mass = jit_calling(drag.added_mass, displaced_mass)
fluid_force_power = jit(drag.fluid_force_power)
stokes_number = jit(drag.stokes_number)
lubricated_restitution = jit(drag.lubricated_restitution)
coulomb_force = jit(electrostatic.coulomb_force)
strip_field = jit(electrostatic.strip_field)
line_charge_field = jit(electrostatic.line_charge_field)
saturation_charge = jit(electrostatic.saturation_charge)
condenser_transfer = jit(electrostatic.condenser_transfer)
gap_potential = jit(electrostatic.gap_potential)
line_magnet_field = jit(magnetic.line_magnet_field)
gradient_force = jit(magnetic.gradient_force)
dipole_force = jit(magnetic.dipole_force)
moment_coefficient = jit(magnetic.moment_coefficient)
body_from_lab = jit(geometry.body_from_lab)
lab_from_body = jit(geometry.lab_from_body)
rigid_point_velocity = jit(geometry.rigid_point_velocity)
contact_lever = jit(geometry.contact_lever)
rounded_polygon_distance = jit(geometry.rounded_polygon_distance)
perimeter_cell = jit(geometry.perimeter_cell)


@jit
def surface_contact(px, py, s, seg, conc, conv):
    """Signed distance [m], normal (body frame, towards the point) and curvature [1/m] of surface
    ``s`` seen from the body-frame point (px, py)."""
    ns, nc = seg.shape[0], conc.shape[0]
    if s < ns:
        d, nx, ny, _ = segment_distance(px, py, seg[s, 0], seg[s, 1], seg[s, 2], seg[s, 3])
        return d, nx, ny, 0.0
    if s < ns + nc:
        k = s - ns
        d, nx, ny = concave_distance(px, py, conc[k, 0], conc[k, 1], conc[k, 2])
        return d, nx, ny, -1.0 / conc[k, 2]
    k = s - ns - nc
    d, nx, ny = convex_distance(px, py, conv[k, 0], conv[k, 1], conv[k, 2])
    return d, nx, ny, 1.0 / conv[k, 2]


@jit
def record_impact(imp, imp_n, t, i, j, kind, speed, px, py):
    """Append the impact row (t [s], i, j, kind, normal closing speed [m/s], x, y [m]) to ``imp``
    at ``imp_n[0]``, the one layout both backends hand to :class:`drumsim.result.Impacts`. The count
    grows even when ``imp`` is full, so that the caller can see how many rows it missed."""
    k = imp_n[0]
    if k < imp.shape[0]:
        imp[k, 0], imp[k, 1], imp[k, 2], imp[k, 3] = t, i, j, kind
        imp[k, 4], imp[k, 5], imp[k, 6] = speed, px, py
    imp_n[0] = k + 1


def segment_bounds(seg):
    """(S, 3) midpoint x, y [m] and half-length [m] of each segment: no point of a segment is
    farther than its half-length from its midpoint (used to skip segments in a search)."""
    out = np.empty((seg.shape[0], 3))
    out[:, 0] = 0.5 * (seg[:, 0] + seg[:, 2])
    out[:, 1] = 0.5 * (seg[:, 1] + seg[:, 3])
    out[:, 2] = 0.5 * np.hypot(seg[:, 2] - seg[:, 0], seg[:, 3] - seg[:, 1])
    return out


@jit
def nearest_surface(px, py, seg, bounds, conc, conv):
    """Id of the surface nearest to the body-frame point (px, py) (by |signed distance|; the
    lowest id of equals), for a contact point that lies on a surface. ``bounds``: from
    :func:`segment_bounds`; a segment whose bound is already farther than the best is skipped,
    which leaves the answer unchanged."""
    ns, nc = seg.shape[0], conc.shape[0]
    best, sid = math.inf, -1
    for s in range(ns, ns + nc + conv.shape[0]):  # circles first: one root each
        d = abs(surface_contact(px, py, s, seg, conc, conv)[0])
        if d < best:
            best, sid = d, s
    for s in range(ns):
        dx, dy = px - bounds[s, 0], py - bounds[s, 1]
        reach = best + bounds[s, 2]
        if dx * dx + dy * dy > reach * reach:
            continue
        d = segment_distance(px, py, seg[s, 0], seg[s, 1], seg[s, 2], seg[s, 3])[0]
        if d < best or (d == best and s < sid):
            best, sid = d, s
    return sid


# --- a clock the kernels can read -------------------------------------------------------------

#: the clock of :func:`cpu_clock_ns`: CPU time of the whole process (every thread), so that what a
#: term costs is not inflated by the other jobs of a shared machine; None where Python has no
#: clock_gettime (then the clock reads 0 and no shares are measured)
CLOCK_ID = getattr(time, "CLOCK_PROCESS_CPUTIME_ID", None)


@intrinsic
def _clock_gettime_ns(typingctx):
    """clock_gettime(CLOCK_ID) in ns, called by name (so that the kernels that read it still cache
    on disk: a ctypes pointer would not); ~0.2 us a call."""
    from llvmlite import ir
    from numba.core import cgutils

    def codegen(context, builder, signature, args):
        i64, i32 = ir.IntType(64), ir.IntType(32)
        if CLOCK_ID is None:
            return ir.Constant(i64, 0)
        ts = cgutils.alloca_once(builder, ir.LiteralStructType([i64, i64]))  # struct timespec
        fn = cgutils.get_or_insert_function(builder.module, ir.FunctionType(i32, [i32, ts.type]), "clock_gettime")
        builder.call(fn, [ir.Constant(i32, CLOCK_ID), ts])
        sec = builder.load(cgutils.gep(builder, ts, 0, 0))
        nsec = builder.load(cgutils.gep(builder, ts, 0, 1))
        return builder.add(builder.mul(sec, ir.Constant(i64, 1_000_000_000)), nsec)

    return types.int64(), codegen


@jit
def cpu_clock_ns():
    """The process's CPU time [ns] (0 where unavailable): the kernels time their force terms with it."""
    return _clock_gettime_ns()
