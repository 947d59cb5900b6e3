"""The Hertz backend's fast paths against its reference paths: the binned neighbour build against
all pairs, a renumbered run against an unrenumbered one mapped back, threads against one thread."""
from __future__ import annotations

import dataclasses

import numpy as np
import pytest

import drumsim
from drumsim.backends import hertz_kernels as k


def bed(duration=0.01, **options):
    """A settled hexagonal barrel (scene ball order) run on for ``duration`` s with the options."""
    scene = drumsim.load_scene("hexagonal_barrel")
    scene = dataclasses.replace(scene, initial=drumsim.InitialState(settle_time=0.01))
    return drumsim.run(scene, duration=duration, frame_dt=duration / 4, progress=False, options=options)


def pair_set(start, nbj):
    return {(i, int(j)) for i in range(len(start) - 1) for j in nbj[start[i]:start[i + 1]]}


@pytest.mark.parametrize("spread", [1e-6, 0.01, 1.0, 50.0])
def test_binned_build_lists_the_brute_force_pairs_at_any_spread(spread):
    """From one cell to the widened-cell case (a box wider than 4 N + 64 cells of the cut-off)."""
    rng = np.random.default_rng(7)
    n = 300
    x = rng.uniform(-spread, spread, (n, 2))
    x[:50] = x[0] + rng.uniform(-0.004, 0.004, (50, 2))  # a cluster in contact, wherever the rest lie
    r = rng.uniform(0.001, 0.003, n)
    lists = []
    for build in (k.build_pairs_cells, k.build_pairs_brute):
        start, nbj = np.zeros(n + 1, np.int64), np.zeros(n * n, np.int64)
        assert build(x, r, 0.0005, start, nbj) >= 0
        for i in range(n):  # rows sorted by j: the carry-over of history merges on that
            assert np.all(np.diff(nbj[start[i]:start[i + 1]]) > 0)
        lists.append(pair_set(start, nbj))
    assert lists[0] == lists[1] and len(lists[0]) >= 49


def test_binned_build_reports_the_room_it_needs():
    rng = np.random.default_rng(1)
    x, r = rng.uniform(-0.01, 0.01, (100, 2)), np.full(100, 0.002)
    start, small = np.zeros(101, np.int64), np.zeros(5, np.int64)
    need = -k.build_pairs_cells(x, r, 0.0, start, small)
    full = np.zeros(need, np.int64)
    assert k.build_pairs_cells(x, r, 0.0, start, full) == need


@pytest.mark.parametrize("nch", [1, 2, 3, 4])
def test_the_pair_search_split_into_chunks_lists_the_serial_search_pairs(nch):
    """build_pairs_split (the rebuild's search on threads; here its serial twin, the same source)
    against build_pairs_binned: the same start and j arrays, or, where a chunk's rows do not fit the
    region its share of the old list gave it, a refusal (the rebuild then searches serially), and
    -needed where the whole list does not fit."""
    from drumsim.backends import neighbour_kernels as nk

    rng = np.random.default_rng(11)
    n = 500
    x = rng.uniform(-0.04, 0.04, (n, 2))
    x[: n // 5] = x[0] + rng.uniform(-0.004, 0.004, (n // 5, 2))  # a dense corner: uneven chunks
    r = rng.uniform(0.001, 0.003, n)
    skin = 0.0005
    cid, cstart, members, ncx = nk.bin_balls(x, nk._cut_off(r, skin), 4 * n + 64)
    start, nbj = np.zeros(n + 1, np.int64), np.zeros(50 * n, np.int64)
    count = nk.build_pairs_binned(x, r, skin, cid, cstart, members, ncx, start, nbj)
    assert count > n
    for old_start in (start, np.zeros(n + 1, np.int64)):  # the old list as guide; none (a first build)
        s2, j2 = np.zeros(n + 1, np.int64), np.zeros(50 * n, np.int64)
        fitted, c2 = nk.build_pairs_split_serial(x, r, skin, cid, cstart, members, ncx, s2, j2, old_start, nch)
        assert fitted and c2 == count
        assert np.array_equal(s2, start) and np.array_equal(j2[:count], nbj[:count])
    # room for exactly the list, an old list that puts all of it in the first chunk
    lopsided = np.full(n + 1, count, np.int64)
    lopsided[0] = 0
    s3, j3 = np.zeros(n + 1, np.int64), np.zeros(count, np.int64)
    fitted, _ = nk.build_pairs_split_serial(x, r, skin, cid, cstart, members, ncx, s3, j3, lopsided, nch)
    assert fitted == (nch == 1)
    s4, j4 = np.zeros(n + 1, np.int64), np.zeros(count - 1, np.int64)  # one pair too few
    fitted, c4 = nk.build_pairs_split_serial(x, r, skin, cid, cstart, members, ncx, s4, j4, start, nch)
    assert not fitted or c4 == -count


def test_renumbered_run_is_the_unrenumbered_run_mapped_back():
    plain = bed(sort_every=0)
    sorted_ = bed(sort_every=1)  # renumber at every rebuild
    assert plain.meta["renumberings"] == 0 and sorted_.meta["renumberings"] >= 3
    assert plain.meta["neighbor_rebuilds"] == sorted_.meta["neighbor_rebuilds"]
    # round-off only: the forces on a ball are summed in another order (1e-15 relative a step);
    # 1e-9 m (1e-6 of a radius) leaves room for its growth over the 0.01 s of collisions
    np.testing.assert_allclose(sorted_.positions, plain.positions, rtol=0, atol=1e-9)
    np.testing.assert_allclose(sorted_.spins, plain.spins, rtol=1e-6, atol=1e-6)
    a, b = plain.impacts, sorted_.impacts
    assert len(a) == len(b)  # the same contacts begin, recorded in the scene's numbering
    np.testing.assert_array_equal(a.i, b.i)
    np.testing.assert_array_equal(a.j, b.j)
    np.testing.assert_array_equal(a.kind, b.kind)


def assert_bit_identical(a, b):
    for name in ("positions", "velocities", "spins", "elastic_energy", "chamber_work", "chamber_torque"):
        np.testing.assert_array_equal(getattr(a, name), getattr(b, name), err_msg=name)
    for name in ("time", "i", "j", "kind", "normal_speed", "position"):
        np.testing.assert_array_equal(getattr(a.impacts, name), getattr(b.impacts, name), err_msg=name)


def test_the_split_into_chunks_gives_the_one_chunk_run_bit_for_bit(monkeypatch):
    """The threads' algorithm (chunks, edge pairs, the logs merged in order) with the chunks run in
    turn in this thread: the same serial kernel, so cheap; the parallel region is tested below."""
    from drumsim.backends.hertz import HertzBackend

    # the same numbering for every count ('auto' sorts on several threads only), renumbered often
    one = bed(threads=1, sort_every=1)
    monkeypatch.setattr(HertzBackend, "_threaded", lambda self: (None, 0))
    for threads in (2, 3, 5):
        many = bed(threads=threads, sort_every=1)
        assert many.meta["threads"] == threads
        assert_bit_identical(many, one)


@pytest.mark.slow  # compiling the parallel kernels takes 1-2 CPU minutes
def test_threads_give_the_one_thread_run_bit_for_bit():
    """The chunks on numba's threads, and the rebuild's passes with them (the list renumbered at
    every rebuild, and at every 2nd: the old list translated, or copied, on the threads; the first
    rebuild is the start's, serial)."""
    for sort_every in (1, 2):
        one = bed(duration=0.004, threads=1, sort_every=sort_every)
        assert one.meta["neighbor_rebuilds"] >= 2
        for threads in (2, 3):  # 3: more chunks than numba has threads (2 on the test machines)
            assert_bit_identical(bed(duration=0.004, threads=threads, sort_every=sort_every), one)


@pytest.mark.slow  # compiles the parallel passes
def test_the_rebuilds_passes_on_threads_do_what_the_serial_ones_do():
    """Each pass the rebuild runs on threads against its serial self on a settled bed's own list
    (with history in its contacts): the old list's copy, the pair search, the history carried over,
    the pairs' constants, the wall candidates."""
    from drumsim.backends import neighbour_kernels as nk
    from drumsim.backends.hertz import HertzBackend
    from drumsim.initial import initial_balls

    scene = drumsim.load_scene("hexagonal_barrel")
    sim = HertzBackend(scene, initial_balls(scene, 0))
    sim.settle(0.15)  # fallen and touching
    b, s, nbr, pairs, walls = sim._balls(), sim._scratch, sim._neighbours(), sim._pairs(), sim._walls()
    count = pairs.start[-1]
    assert pairs.on[:count].sum() > len(b.r) and np.any(pairs.h[:count, 0] != 0.0)

    def clone(t):
        return type(t)(*[a.copy() for a in t])

    def same(a, b, listed=None, fields=None):
        return all(np.array_equal(x if listed is None or f == "start" else x[:listed],
                                  y if listed is None or f == "start" else y[:listed])
                   for f, x, y in zip(a._fields, a, b) if fields is None or f in fields)

    for nch in (2, 3):
        one, many = clone(nbr.spare), clone(nbr.spare)
        nk.copy_pairs(pairs, one)
        nk.copy_pairs_split(pairs, many, nch)
        assert same(one, many, count) and same(one, pairs, count, ("start", "j", "h", "on"))  # the spare has no k
        x, r = s.xt, b.r
        cid, cstart, members, ncx = nk.bin_balls(x, nk._cut_off(r, nbr.skin), 4 * len(r) + 64)
        new1, new2 = clone(pairs), clone(pairs)
        c1 = nk.build_pairs_binned(x, r, nbr.skin, cid, cstart, members, ncx, new1.start, new1.j)
        fitted, c2 = nk.build_pairs_split(x, r, nbr.skin, cid, cstart, members, ncx, new2.start, new2.j,
                                          pairs.start, nch)
        assert fitted and c1 == c2 and np.array_equal(new1.start, new2.start) and np.array_equal(new1.j[:c1], new2.j[:c1])
        nk.carry_history(one, new1)
        nk.carry_history_split(one, new2, nch)
        k.pair_constants(b, sim._normal(), sim._friction(), new1)
        k.pair_constants_split(b, sim._normal(), sim._friction(), new2, nch)
        assert same(new1, new2, c1)
        w1, w2 = clone(walls), clone(walls)
        assert nk.build_walls(nbr.xb, r, nbr.skin, w1) and nk.build_walls_split(nbr.xb, r, nbr.skin, w2, nch)
        assert same(w1, w2)


def test_the_pairs_constants_are_the_contact_laws_for_the_balls_listed_now():
    """``Pairs.k`` (computed at each rebuild and kernel call, read by every contact) against the
    plain effect functions for the pair's balls, after renumberings have moved the balls."""
    from drumsim.backends.hertz import HertzBackend
    from drumsim.effects.contact import damping_coefficient, effective_mass, effective_radius, hertz_stiffness
    from drumsim.effects.friction import mindlin_coefficient, tangential_damping_coefficient
    from drumsim.initial import initial_balls

    scene = drumsim.load_scene("hexagonal_barrel")
    scene = dataclasses.replace(scene, initial=drumsim.InitialState(settle_time=0.01))
    sim = HertzBackend(scene, initial_balls(scene, seed=0), options={"sort_every": 1})
    sim.settle(scene.initial.settle_duration)
    sim.advance(0.01)
    assert sim.counters[2] >= 2  # renumbered
    assert sim._friction_on  # so that the Mindlin constants are filled
    start, nbj, got = sim.nb_start, sim.nb_j, sim.nb_k
    rows = [(i, int(nbj[q]), q) for i in range(len(start) - 1) for q in range(start[i], start[i + 1])]
    assert len(rows) > 100
    for i, j, q in rows:
        a, b = sim.mat[i], sim.mat[j]
        rstar = effective_radius(sim.r[i], 1.0 / sim.r[j])
        mstar = effective_mass(sim.m[i], sim.m[j])
        n0 = hertz_stiffness(sim.estar[a, b], rstar)
        ieff = sim.inertia[i] * sim.inertia[j] / (sim.inertia[i] + sim.inertia[j])
        kt0 = mindlin_coefficient(sim.gstar[a, b], rstar)
        want = [n0, damping_coefficient(sim.gamma[a, b], mstar, n0), kt0,
                tangential_damping_coefficient(sim.gamma[a, b], mstar, kt0), rstar, mstar, ieff]
        np.testing.assert_allclose(got[q], want, rtol=1e-14, err_msg=f"pair {i}-{j}")
    # without rolling resistance (or a lubricated restitution) only the four columns contacts read
    no_roll = dataclasses.replace(scene, effects=tuple(e for e in scene.effects if e != "rolling"))
    lean = HertzBackend(no_roll, initial_balls(no_roll, seed=0))
    lean.advance(0.002)
    assert lean.nb_k.shape[1] == 4 < sim.nb_k.shape[1]
    q = lean.nb_start[-1] - 1
    i = int(np.searchsorted(lean.nb_start, q, side="right") - 1)
    j = int(lean.nb_j[q])
    a, b = lean.mat[i], lean.mat[j]
    rstar = effective_radius(lean.r[i], 1.0 / lean.r[j])
    mstar = effective_mass(lean.m[i], lean.m[j])
    n0, kt0 = hertz_stiffness(lean.estar[a, b], rstar), mindlin_coefficient(lean.gstar[a, b], rstar)
    np.testing.assert_allclose(lean.nb_k[q], [n0, damping_coefficient(lean.gamma[a, b], mstar, n0), kt0,
                                              tangential_damping_coefficient(lean.gamma[a, b], mstar, kt0)],
                               rtol=1e-14)


def test_auto_threads_take_a_second_core_only_for_a_large_bed_on_an_idle_machine(monkeypatch):
    """'auto' (the default): 2 threads from 2000 balls where the load average leaves a core idle,
    else 1 (a busy core makes the per-step barriers wait); an explicit count is kept as given."""
    import numba

    from drumsim.backends import hertz

    monkeypatch.setattr(numba.config, "NUMBA_NUM_THREADS", 8)
    monkeypatch.setattr(hertz.os, "sched_getaffinity", lambda pid: {0, 1}, raising=False)
    for load, n, want in ((0.1, 4000, 2), (0.9, 2000, 2), (1.9, 4000, 1), (3.0, 100_000, 1), (0.0, 1999, 1)):
        monkeypatch.setattr(hertz.os, "getloadavg", lambda: (load, load, load))
        assert hertz.HertzBackend._thread_count("auto", n) == want, (load, n)
    assert hertz.HertzBackend._thread_count(3, 10) == 3
    # every run that 'auto' puts on threads is renumbered in cell order (chunks are ranges of numbers)
    assert hertz.HertzBackend._sort_count("auto", 2 * hertz.AUTO_BALLS_PER_THREAD) > 0


def test_a_sweeps_jobs_run_on_one_thread_unless_asked_otherwise():
    from drumsim.sweeps import Job, _one_thread

    def job(backend, options):
        return Job("k", {}, 0, {}, backend, 0.1, None, options, dict, False)

    assert _one_thread(job("hertz", {}))["threads"] == 1
    assert _one_thread(job("hertz", {"threads": 2}))["threads"] == 2
    assert "threads" not in _one_thread(job("pymunk", {}))  # pymunk has no such option
