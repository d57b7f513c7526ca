"""Threaded pair forces of the inertial integrator (simulator.integrators.pair_sums): the same numbers as the
plain serial pair loop (forces.pair_forces, the oracle), bit for bit with any number of threads; the incidence list; threads as a run-time option.

Thread counts are set explicitly (CI has two cores). The first threaded call in a fresh numba
cache compiles the threaded kernel (about a minute).
"""

from __future__ import annotations

import copy
import json
import math
import os

import numba
import numpy as np
import pytest
import xarray as xr

from simulator import SimulationConfig, simulate
from simulator import forces as fk
from simulator import body_forces as bf
from simulator.integrators.inertial import InertialVerlet, evaluate_forces
from simulator.neighbours import allocate
from simulator.packing import make_packing
from simulator.integrators.pair_sums import (PAIR_CHUNK, allocate_buffers, build_incidence, gathered_pair_terms,
                                             merge_chunks, pair_chunk, scatter_forces)
from simulator.state import C_BUILDS, C_STEP, System, make_system
from simulator.sweep import POINTS_DIR, Sweep, run_sweep, slurm_script
from simulator.threads import check_threads

from test_sweep_runners import ar1_runner, threads_runner

pytestmark = pytest.mark.skipif(numba.config.NUMBA_NUM_THREADS < 2, reason="needs numba to allow two threads")

STATE = ("pos", "vel", "omega", "force", "torque", "disp", "orientation", "counters", "params", "stress", "stats")


def _list_state(system: System) -> dict:
    nl = system.nlist
    n = int(nl.n_pairs[0])
    return {"pair_i": nl.pair_i[:n], "pair_j": nl.pair_j[:n], "xi": nl.xi[:n], "sliding": nl.sliding[:n]}


def assert_same_state(a: System, b: System, *, stress_rtol: float = 0.0) -> None:
    """Bit for bit, except (when stress_rtol > 0) the stress accumulator, to that tolerance."""
    for name in STATE:
        if name == "stress" and stress_rtol:
            np.testing.assert_allclose(a.stress, b.stress, rtol=stress_rtol, atol=0, err_msg=name)
        else:
            np.testing.assert_array_equal(getattr(a, name), getattr(b, name), err_msg=name)
    for name, value in _list_state(a).items():
        np.testing.assert_array_equal(value, _list_state(b)[name], err_msg=name)


def dense_random_system(seed: int, rotation: bool, N: int = 200) -> System:
    """A frictional, repulsive, active, sheared suspension with overlaps, random velocities and spins,
    a contact history and a Lees–Edwards offset of about 0.37 L, its forces evaluated."""
    rng = np.random.default_rng(seed)
    config = SimulationConfig(phi=0.56, N=N, f_r=2.0, f_a=20.0, mu_p=1.0, seed=seed, lubrication_rotation=rotation)
    packing = make_packing(N, 0.56, seed=seed)
    pos = (packing.position + rng.normal(scale=0.04, size=packing.position.shape)) % packing.box_length
    system = make_system(config, pos, packing.radius, packing.box_length)
    system.vel += rng.normal(scale=0.5, size=system.vel.shape)
    system.omega += rng.normal(scale=0.5, size=system.omega.shape)
    system.counters[C_STEP] = round(0.37 / system.dt) + 1000 * seed
    InertialVerlet().prepare(system)
    nl = system.nlist
    n = int(nl.n_pairs[0])
    nl.xi[:n] = rng.normal(scale=0.02, size=(n, 3))  # zeroed again for pairs not in contact; some slide
    nl.sliding[:n] = rng.integers(0, 2, n)
    return system


def _interacting_pairs(system: System) -> dict:
    """What the configuration exercises: contacts, sliding contacts, pairs across the y boundary, unequal radii."""
    from simulator.box import minimum_image_array

    nl = system.nlist
    n = int(nl.n_pairs[0])
    i, j = nl.pair_i[:n], nl.pair_j[:n]
    dr, k = minimum_image_array(system.pos[j] - system.pos[i], system.box_length, system.params[0].shift)
    gap = np.linalg.norm(dr, axis=1) - system.radius[i] - system.radius[j]
    near = gap < 0.5 * np.minimum(system.radius[i], system.radius[j])
    return {"contacts": int((gap < 0).sum()), "sliding": int(nl.sliding[:n][gap < 0].sum()),
            "across_y": int((near & (k != 0)).sum()), "unequal": int((near & (system.radius[i] != system.radius[j])).sum()),
            "chunks": -(-n // PAIR_CHUNK)}


def _chunked_evaluations(system: System) -> dict:
    """The pair and body forces of ``system`` summed three ways, each on its own copy: by the plain
    serial pair loop (forces.pair_forces, the oracle), by chunks serially (scatter) and by chunks
    and then per particle (gather, its two passes called one chunk and one particle at a time)."""
    results = {}
    for label in ("loop", "scatter", "gather"):
        s = copy.deepcopy(system)
        nl = s.nlist
        n_pair = int(nl.n_pairs[0])
        stress, stats = np.zeros((3, 6)), np.zeros(fk.N_STATS)
        if label == "loop":
            evaluate_forces(s.pos, s.vel, s.omega, s.radius, s.orientation, s.force, s.torque, nl.pair_i, nl.pair_j,
                            nl.n_pairs, nl.xi, nl.sliding, s.params, s.flags, stress, stats)
        else:
            b = allocate_buffers(s.n, nl.capacity)
            n_chunks = -(-n_pair // PAIR_CHUNK)
            means = bf.driving_means(s.orientation, s.flags)
            if label == "scatter":
                scatter_forces(n_chunks, s.pos, s.vel, s.omega, s.radius, s.orientation, *means, nl.pair_i, nl.pair_j,
                               n_pair, nl.xi, nl.sliding, s.params, s.flags, s.force, s.torque, stats, b.pair_active,
                               b.pair_terms, b.chunk_stress, b.chunk_stats)
            else:
                build_incidence(nl.pair_i, nl.pair_j, n_pair, b.incidence_start, b.incidence, b.incidence_fill)
                for c in range(n_chunks):
                    pair_chunk(c, s.pos, s.vel, s.omega, s.radius, nl.pair_i, nl.pair_j, n_pair, nl.xi, nl.sliding,
                               s.params, s.flags, stats, b.pair_active, b.pair_terms, b.chunk_stress, b.chunk_stats)
                use_rotation = bool(s.flags[0].lubrication and s.flags[0].rotation)
                for i in range(s.n):
                    terms = gathered_pair_terms(i, s.radius[i], use_rotation, b.incidence_start, b.incidence,
                                                b.pair_active, b.pair_terms)
                    s.force[i], s.torque[i] = terms[:3], terms[3:]
                    bf.add_body_forces(i, s.pos, s.vel, s.omega, s.radius, s.orientation, *means, s.params, s.flags,
                                       s.force, s.torque)
            merge_chunks(n_chunks, b.chunk_stress, b.chunk_stats, stress, stats)
        s.stress[:] = stress
        s.stats[:] = stats
        results[label] = s
    return results


@pytest.mark.parametrize("seed,rotation", [(0, False), (1, True), (2, False), (3, True)])
def test_scatter_and_gather_give_the_forces_of_pair_forces_on_dense_random_configurations(seed, rotation):
    start = dense_random_system(seed, rotation)
    exercised = _interacting_pairs(start)
    assert exercised["contacts"] > 20 and exercised["sliding"] > 0, exercised
    assert exercised["across_y"] > 0 and exercised["unequal"] > 0 and exercised["chunks"] >= 3, exercised
    # one evaluation: forces, torques, histories, the maxima of the plain loop, bit for bit; the
    # stress summed by chunks differs from its pair-by-pair sum at round-off only (a few ulps of
    # each of ~1000 terms of both signs: 1e-12 relative is far above that and far below any bug)
    evaluations = _chunked_evaluations(start)
    assert np.abs(evaluations["loop"].force).max() > 0
    for label in ("scatter", "gather"):
        assert_same_state(evaluations["loop"], evaluations[label], stress_rtol=1e-12)
    assert_same_state(evaluations["scatter"], evaluations["gather"])
    # stepping: the kernel's serial and threaded sums give one trajectory, bit for bit, and each
    # step's forces are again those of the plain loop at the state reached
    runs = {}
    for label, options in (("scatter", dict(threads=1)), ("gather 1", dict(threads=1, pair_sum="gather")),
                           ("gather 2", dict(threads=2))):
        system = copy.deepcopy(start)
        for _ in range(3):  # one step at a time: the history carried from step to step
            status, _ = InertialVerlet(**options).advance(system, 1, overlap_abort=10.0)
            assert status == 0
        runs[label] = system
    assert_same_state(runs["scatter"], runs["gather 1"])
    assert_same_state(runs["scatter"], runs["gather 2"])
    assert not np.array_equal(runs["scatter"].pos, start.pos)
    evaluations = _chunked_evaluations(runs["scatter"])
    assert_same_state(evaluations["loop"], evaluations["gather"], stress_rtol=1e-12)


def _tight_list_system(seed: int = 3) -> tuple[System, SimulationConfig]:
    """N = 100 with a skin of 0.005 a and a list exactly full: rebuilds every few hundred steps, and overflows."""
    config = SimulationConfig(phi=0.55, N=100, f_r=2.0, f_a=40.0, mu_p=1.0, seed=seed)
    packing = make_packing(config.N, config.phi, seed=seed)
    system = make_system(config, packing.position, packing.radius, packing.box_length)
    system.nlist = allocate(system.radius, system.box_length, config.lubrication_cutoff, 0.005)
    InertialVerlet().prepare(system)
    system.nlist = system.nlist.grown(int(system.nlist.n_pairs[0]))
    return system, config


def test_one_and_two_threads_give_bitwise_identical_runs_through_rebuilds_and_growth():
    start, config = _tight_list_system()
    runs = []
    for options in (dict(threads=1), dict(threads=2), dict(threads=1, pair_sum="gather")):
        system = copy.deepcopy(start)
        integrator = InertialVerlet(**options)
        for _ in range(4):
            assert integrator.advance(system, 600, config.max_overlap_abort)[0] == 0
        runs.append(system)
    one, two, gathered = runs
    assert one.counters[C_BUILDS] - start.counters[C_BUILDS] >= 3
    assert one.nlist.capacity > start.nlist.capacity  # the list grew
    assert one.stress.any() and one.stats[fk.STAT_MAX_OVERLAP] > 0
    assert_same_state(one, two)
    assert_same_state(one, gathered)


def test_threaded_compilation_on_one_thread_is_the_serial_one():
    start, config = _tight_list_system(seed=4)
    start.nlist = start.nlist.grown(2 * start.nlist.capacity)  # room enough: no overflow to handle here
    serial = copy.deepcopy(start)
    InertialVerlet(threads=1, pair_sum="gather").advance(serial, 800, config.max_overlap_abort)
    threaded = copy.deepcopy(start)
    integrator = InertialVerlet(threads=2)
    before = numba.get_num_threads()
    numba.set_num_threads(1)
    try:
        # the threaded kernel, run by numba on one thread (numba_threads(2) would ask for two)
        from simulator.integrators.inertial import _advance_verlet_threaded
        status, _ = _advance_verlet_threaded(*integrator.kernel_args(threaded, 800, config.max_overlap_abort))
    finally:
        numba.set_num_threads(before)
    assert status == 0
    assert serial.counters[C_BUILDS] > start.counters[C_BUILDS]
    assert_same_state(serial, threaded)


def test_the_thread_count_is_restored_after_a_threaded_run():
    system, config = _tight_list_system(seed=5)
    before = numba.get_num_threads()
    numba.set_num_threads(1)
    try:
        InertialVerlet(threads=2).advance(system, 50, config.max_overlap_abort)
        assert numba.get_num_threads() == 1
    finally:
        numba.set_num_threads(before)


def brute_force_incidence(pair_i, pair_j, n_pairs, n_particles):
    """For each particle, 2 p + end for every pair p it belongs to, by scanning the whole list."""
    return [[2 * p + (0 if pair_i[p] == i else 1) for p in range(n_pairs) if i in (pair_i[p], pair_j[p])]
            for i in range(n_particles)]


def _incidence_of(buffers, n_particles):
    start, entries = buffers.incidence_start, buffers.incidence
    return [entries[start[i]:start[i + 1]].tolist() for i in range(n_particles)]


def test_incidence_list_matches_a_brute_force_one_on_random_lists():
    rng = np.random.default_rng(0)
    for n_particles, n_pairs, capacity in ((1, 0, 4), (7, 0, 3), (30, 6, 10), (9, 15, 20), (40, 300, 300), (25, 120, 400)):
        # pairs i < j as in a neighbour list, in any order, some particles in none
        ends = np.zeros((capacity, 2), np.int64)
        if n_particles > 1:
            ends = np.sort([rng.choice(n_particles, 2, replace=False) for _ in range(capacity)], axis=1)
        pair_i, pair_j = ends[:, 0].copy(), ends[:, 1].copy()
        buffers = allocate_buffers(n_particles, capacity)
        buffers.incidence[:] = -7  # stale entries must not show through
        build_incidence(pair_i, pair_j, n_pairs, buffers.incidence_start, buffers.incidence, buffers.incidence_fill)
        assert _incidence_of(buffers, n_particles) == brute_force_incidence(pair_i, pair_j, n_pairs, n_particles)
        assert buffers.incidence_start[-1] == 2 * n_pairs


def test_the_integrators_incidence_list_follows_rebuilds_and_growth():
    system, config = _tight_list_system(seed=6)
    integrator = InertialVerlet(threads=2)
    capacities, builds = {system.nlist.capacity}, set()
    for _ in range(6):
        assert integrator.advance(system, 400, config.max_overlap_abort)[0] == 0
        nl = system.nlist
        buffers = integrator.buffers(system)
        assert buffers.capacity == nl.capacity and buffers.incidence.shape == (2 * nl.capacity,)
        expected = brute_force_incidence(nl.pair_i, nl.pair_j, int(nl.n_pairs[0]), system.n)
        assert _incidence_of(buffers, system.n) == expected
        capacities.add(nl.capacity)
        builds.add(int(system.counters[C_BUILDS]))
    assert len(builds) >= 3 and len(capacities) >= 2  # checked after several rebuilds and a growth


SMALL = dict(N=40, phi=0.5, f_r=2.0, f_a=20.0, strain=0.02, sample_every=0.01, seed=4)


def test_simulate_with_one_or_two_threads_gives_identical_datasets_and_checkpoints_resume_across_counts(tmp_path):
    config = SimulationConfig(**SMALL, checkpoint_every=0.01)
    one = simulate(config, progress=False, threads=1)
    two = simulate(config, progress=False, threads=2)
    xr.testing.assert_identical(one, two)
    # a checkpoint written with two threads resumes with one: threads are not part of its identity
    path = tmp_path / "run.npz"
    simulate(config.replace(strain=0.01), checkpoint_path=path, progress=False, threads=2)
    meta = json.loads(str(np.load(path)["meta"]))
    assert "threads" not in json.dumps(meta)
    resumed = simulate(config, checkpoint_path=path, progress=False, threads=1)
    xr.testing.assert_identical(one, resumed)
    assert "threads" not in config.to_dict() and "threads" not in one.attrs


def test_a_sweep_with_threads_has_the_same_ids_and_runs(tmp_path):
    sweep = Sweep(phi=(0.5,), gamma_dot_star=(1.0,), N=(30,), strain=(0.02,), replicas=1,
                  settings={"sample_every": 0.01, "checkpoint_every": 0.01}, name="threads")
    reports = {t: run_sweep(sweep, tmp_path / f"t{t}", progress=False, max_workers=1, threads=t) for t in (1, 2)}
    assert all(r.ok for r in reports.values())
    manifests = [json.loads((tmp_path / f"t{t}" / "manifest.json").read_text()) for t in (1, 2)]
    assert manifests[0]["points"] == manifests[1]["points"]
    point = sweep.state_points()[0].id
    runs = [xr.load_dataset(tmp_path / f"t{t}" / POINTS_DIR / point / "run.nc", engine="h5netcdf") for t in (1, 2)]
    xr.testing.assert_identical(*runs)


def test_the_cli_passes_threads_to_the_simulator(tmp_path, capsys):
    from scalingrheo.cli import main

    outputs = []
    for threads in ("1", "2"):
        out = tmp_path / f"run{threads}.nc"
        assert main(["simulate", "--phi", "0.5", "--N", "40", "--f-r", "2", "--strain", "0.01", "--sample-every", "0.01",
                     "--threads", threads, "-o", str(out), "--no-progress"]) == 0
        outputs.append(xr.load_dataset(out, engine="h5netcdf"))
    xr.testing.assert_identical(*outputs)
    too_many = str(numba.config.NUMBA_NUM_THREADS + 1)
    assert main(["simulate", "--phi", "0.5", "--N", "40", "--strain", "0.01", "--threads", too_many,
                 "-o", str(tmp_path / "x.nc"), "--no-progress"]) == 2
    assert "NUMBA_NUM_THREADS" in capsys.readouterr().err


def test_bad_thread_options_are_refused_with_a_reason(tmp_path):
    for bad in (0, -1, True, 1.5, "2"):
        with pytest.raises(ValueError, match="whole number"):
            check_threads(bad)
    with pytest.raises(ValueError, match="NUMBA_NUM_THREADS"):
        check_threads(numba.config.NUMBA_NUM_THREADS + 1)
    assert check_threads(numba.config.NUMBA_NUM_THREADS + 1, local=False) == numba.config.NUMBA_NUM_THREADS + 1
    system, config = _tight_list_system(seed=7)
    with pytest.raises(ValueError, match="serial"):
        InertialVerlet(threads=2, pair_sum="scatter").advance(system, 1, config.max_overlap_abort)
    with pytest.raises(ValueError, match="pair_sum"):
        InertialVerlet(pair_sum="fast")
    sweep = Sweep(phi=(0.5,), gamma_dot_star=(1.0,), N=(20,), strain=(0.1,), replicas=1, name="toy")
    with pytest.raises(ValueError, match="takes no threads argument"):
        run_sweep(sweep, tmp_path / "toy", runner=ar1_runner, progress=False, threads=2)


def test_slurm_tasks_use_their_cores_as_threads_when_the_runner_can(tmp_path):
    sweep = Sweep(phi=(0.5,), gamma_dot_star=(1.0,), N=(20,), strain=(0.1,), replicas=1, name="toy")
    default = slurm_script(sweep, tmp_path / "a", cpus_per_task=4).splitlines()[-1]
    assert "--threads 4" in default
    assert "--threads" not in slurm_script(sweep, tmp_path / "b", cpus_per_task=1).splitlines()[-1]
    toy = slurm_script(sweep, tmp_path / "c", cpus_per_task=4, runner="test_sweep_runners:ar1_runner").splitlines()[-1]
    assert "--threads" not in toy


def test_a_process_pool_hands_threads_to_the_runner(tmp_path):
    sweep = Sweep(phi=(0.5, 0.52), gamma_dot_star=(1.0,), N=(20,), strain=(0.1,), replicas=1, name="toy")
    report = run_sweep(sweep, tmp_path, runner=threads_runner, progress=False, max_workers=2, threads=2)
    assert report.ok and len(report.done) == 2
    for p in sweep.state_points():
        run = xr.load_dataset(tmp_path / POINTS_DIR / p.id / "run.nc", engine="h5netcdf")
        assert run.attrs["threads"] == 2 and run.attrs["worker_pid"] != os.getpid()


def test_forked_single_threaded_workers_run_after_threaded_kernels_ran_here(tmp_path):
    # GNU OpenMP does not survive fork(); one thread must therefore never touch it
    system, config = _tight_list_system(seed=8)
    InertialVerlet(threads=2).advance(system, 20, config.max_overlap_abort)
    sweep = Sweep(phi=(0.5,), gamma_dot_star=(1.0,), N=(30,), strain=(0.02,), replicas=2,
                  settings={"sample_every": 0.01, "checkpoint_every": 0.02}, name="forked")
    report = run_sweep(sweep, tmp_path, progress=False, max_workers=2)
    assert report.ok and len(report.done) == 2, report.summary()
    assert math.isfinite(float(xr.load_dataset(tmp_path / POINTS_DIR / sweep.state_points()[0].id / "run.nc",
                                               engine="h5netcdf")["eta_r"][-1]))
