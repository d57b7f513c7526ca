"""The simulation driver: datasets, determinism, restarts, the blow-up guard and skipped force types."""

from __future__ import annotations

import math
import re
import shutil
from pathlib import Path

import numpy as np
import pytest
import xarray as xr

from data_schema import RUN
from simulator import SimulationConfig, SimulationError, make_packing, simulate
from simulator.config import ConfigError
from simulator import forces as fk
from simulator.checkpoint import CheckpointError, load_checkpoint
from simulator.integrators.inertial import InertialVerlet
from simulator.parameters import PARAMS_DTYPE
from simulator.state import make_params, make_system

SMALL = dict(N=40, phi=0.5, f_r=2.0, strain=0.02, sample_every=0.01, seed=4)


def test_simulate_returns_a_valid_run_dataset_with_consistent_parts():
    config = SimulationConfig(**SMALL, f_a=5.0)
    ds = simulate(config, progress=False)
    RUN.validate(ds)
    assert ds.sizes["time"] == 2
    np.testing.assert_allclose(ds["strain"], [0.01, 0.02], rtol=1e-12)
    parts = ds["sigma_xy_contact"] + ds["sigma_xy_lubrication"] + ds["sigma_xy_repulsion"] + ds["sigma_xy_solvent"]
    np.testing.assert_allclose(ds["sigma_xy"], parts, rtol=1e-12)
    np.testing.assert_allclose(ds["eta_r"], ds["sigma_xy"], rtol=1e-12)  # eta_f = shear_rate = 1
    np.testing.assert_allclose(ds["sigma_star"], ds["sigma_xy"] / 2.0, rtol=1e-12)
    assert (ds["sigma_xy_lubrication"] > 0).all()  # shear makes positive shear stress
    assert (ds["pressure"] > 0).all()              # and compression
    assert ds.attrs["stress_parts"] == "contact,lubrication,repulsion,solvent"
    assert (ds["n_sticking"] + ds["n_sliding"] == ds["n_contacts"]).all()
    np.testing.assert_allclose(ds["contact_number"], 2 * ds["n_contacts"] / 40)
    assert ds.sizes["bond"] == int(ds["n_contacts"][-1])
    assert ds.attrs["sigma_a_star"] == pytest.approx(5.0 / (6 * math.pi))


def test_same_seed_gives_identical_runs_and_another_seed_does_not():
    config = SimulationConfig(**SMALL, f_a=20.0)
    a = simulate(config, progress=False)
    b = simulate(config, progress=False)
    xr.testing.assert_identical(a, b)
    c = simulate(config.replace(seed=5), progress=False)
    assert not np.array_equal(a["sigma_xy"].values, c["sigma_xy"].values)


def test_resumed_run_is_bitwise_identical_to_an_uninterrupted_one(tmp_path):
    config = SimulationConfig(**{**SMALL, "strain": 0.04}, f_a=20.0, checkpoint_every=0.02)
    whole = simulate(config, progress=False)
    path = tmp_path / "run.npz"
    first = simulate(config.replace(strain=0.02), checkpoint_path=path, progress=False)
    assert path.exists() and first.sizes["time"] == 2
    resumed = simulate(config, checkpoint_path=path, progress=False)
    xr.testing.assert_identical(whole, resumed)
    # a checkpoint of another state point is refused, with the differing settings named
    with pytest.raises(CheckpointError, match="f_a"):
        simulate(config.replace(f_a=1.0), checkpoint_path=path, progress=False)


LEGACY_PARAMS = ("box_length", "shift", "shear_rate", "eta_f", "k_n", "k_t", "mu_p", "f_r", "debye_length", "f_a",
                 "reach", "gap_clamp", "dt")
"""The first entries of the float parameter vector that checkpoints held before the parameter record
(simulator.parameters), named by today's fields: the Lees-Edwards offset ``shift`` was entry 1."""


def as_legacy_vector(stored: np.ndarray) -> np.ndarray:
    """A checkpoint's stored parameter record written as the float vector of the older checkpoints."""
    return np.array([float(stored[name][0]) for name in LEGACY_PARAMS])


def _resumed_from_rewritten(tmp_path, rewrite):
    """A run, and the same run resumed from its halfway checkpoint after ``rewrite(data)`` changed the
    stored arrays."""
    import json

    config = SimulationConfig(**{**SMALL, "strain": 0.04}, f_a=20.0, checkpoint_every=0.02, tumbling="asynchronous")
    whole = simulate(config, progress=False)
    path = tmp_path / "run.npz"
    simulate(config.replace(strain=0.02), checkpoint_path=path, progress=False)
    with np.load(path) as opened:
        data = {k: opened[k] for k in opened.files}
    json.loads(str(data["meta"]))  # still a valid checkpoint header
    rewrite(data)
    np.savez(path, **data)
    return whole, simulate(config, checkpoint_path=path, progress=False)


def test_a_checkpoint_vector_in_another_layout_cannot_put_a_value_in_the_wrong_slot(tmp_path):
    """The kernels' parameter and flag records of a resumed run come from its configuration, not from
    the checkpoint's stored arrays: a checkpoint of the float-vector layout before the records, with its
    entries after the Lees-Edwards offset scrambled and cut short, still resumes bit for bit."""
    def rewrite(data):
        params = as_legacy_vector(data["params"])
        params[2:] = params[2:][::-1]
        data["params"] = params[:11]
        data["flags"] = np.array([0, 1, 1, 1], np.int64)

    whole, resumed = _resumed_from_rewritten(tmp_path, rewrite)
    xr.testing.assert_identical(whole, resumed)


def test_a_checkpoint_record_with_other_fields_resumes_bit_for_bit(tmp_path):
    """A stored record of another version (fields reordered, one gone, one unknown) is read by name."""
    def rewrite(data):
        stored = data["params"]
        names = [n for n in reversed(stored.dtype.names) if n != "f_a"]
        other = np.zeros(1, [(n, np.float64) for n in names] + [("a_field_of_the_future", np.float64)])
        for n in names:
            other[n] = stored[n]
        other["a_field_of_the_future"] = 7.0
        data["params"] = other
        data["flags"] = np.zeros(1, [("osp", np.bool_)])

    whole, resumed = _resumed_from_rewritten(tmp_path, rewrite)
    xr.testing.assert_identical(whole, resumed)


OLD_CHECKPOINT = Path(__file__).parent / "data" / "simulator" / "checkpoint_1ecae2a.npz"
OLD_CHECKPOINT_CONFIG = dict(N=40, phi=0.5, f_r=2.0, f_a=20.0, tumbling="asynchronous", osp_amplitude=0.5,
                             osp_frequency=10.0, sample_every=0.01, checkpoint_every=0.02, seed=4)


def test_a_checkpoint_written_before_the_parameter_record_resumes(tmp_path):
    """A checkpoint of the code before the records (tests/data/simulator/README.md: float and int
    vectors, at strain 0.02 of a run with activity and orthogonal superposition) resumes to the run
    this code makes from the start. On the machine that wrote it the two are the same bit for bit;
    the comparison allows 1e-12 relative, as the pump-off reference does, for a libm that rounds
    exp/log differently in the first half, which this code recomputes."""
    config = SimulationConfig(**OLD_CHECKPOINT_CONFIG, strain=0.04)
    path = tmp_path / "run.npz"
    shutil.copyfile(OLD_CHECKPOINT, path)
    with np.load(path) as stored:
        assert stored["params"].dtype.names is None and stored["params"].shape == (20,)  # the old layout
    system, _ = load_checkpoint(path, config)
    fresh, fresh_flags = make_params(config, system.box_length)
    for name in PARAMS_DTYPE.names:  # every fixed field from the configuration, the offsets from the state
        if name not in ("shift", "shift_z", "rate_z"):
            assert system.params[0][name] == fresh[0][name], name
    assert system.params[0].shift != 0.0 and system.params[0].shift_z != 0.0 and system.params[0].rate_z != 0.0
    assert system.flags.tobytes() == fresh_flags.tobytes()
    resumed = simulate(config, checkpoint_path=path, progress=False)
    whole = simulate(config, progress=False)
    assert resumed.sizes["time"] == whole.sizes["time"] == 4
    for name in ("sigma_xy", "sigma_yz", "sigma_xy_contact", "sigma_xy_swim", "pressure", "max_overlap"):
        np.testing.assert_allclose(resumed[name].values, whole[name].values, rtol=1e-12, atol=0, err_msg=name)
    np.testing.assert_allclose(resumed["position"].values, whole["position"].values, rtol=1e-12, atol=0)


@pytest.mark.parametrize("case", ["dense_no_repulsion", "strong_activity", "overlapping_start"])
def test_hard_cases_run_without_blowing_up(case):
    if case == "dense_no_repulsion":
        config = SimulationConfig(N=60, phi=0.60, f_r=0.0, strain=0.02, seed=1)
        ds = simulate(config, progress=False)
    elif case == "strong_activity":
        config = SimulationConfig.from_sigma_a_star(200.0, N=40, phi=0.56, f_r=1.0, strain=0.02, seed=2)
        ds = simulate(config, progress=False)
    else:
        config = SimulationConfig(N=40, phi=0.56, f_r=1.0, strain=0.02, seed=3)
        packing = make_packing(40, 0.56, seed=3, tolerance=0.05)
        system = make_system(config, packing.position, packing.radius, packing.box_length)
        integrator = InertialVerlet()
        integrator.prepare(system)
        assert packing.max_overlap > 0.02
        status, _ = integrator.advance(system, config.steps_per_sample // 10, config.max_overlap_abort)
        early = system.stats[fk.STAT_MAX_OVERLAP]
        integrator.advance(system, 3 * config.steps_per_sample, config.max_overlap_abort)
        system.stats[:] = 0.0
        status2, _ = integrator.advance(system, config.steps_per_sample, config.max_overlap_abort)
        assert status == status2 == 0 and np.isfinite(system.vel).all()
        # the initial overlaps are pushed apart (slowly: the clamped lubrication resists)
        assert system.stats[fk.STAT_MAX_OVERLAP] < 0.6 * early
        return
    RUN.validate(ds)
    assert np.isfinite(ds["eta_r"]).all() and (ds["eta_r"] > 1).all()
    assert float(ds["max_overlap"].max()) < 0.02  # the default k_n keeps overlaps near 1 % of a


def test_too_large_time_step_raises_a_clear_error():
    config = SimulationConfig(**SMALL, dt=2e-4)
    with pytest.raises(SimulationError) as err:
        simulate(config, progress=False)
    text = str(err.value)
    for needed in ("strain", "phi = 0.5", "f_r = 2", "dt = ", "smaller dt", "k_n", "particle"):
        assert needed in text


def _advance_pair(config, flag, param, value):
    """Two identical systems, the second with one force type switched on at a zero amplitude."""
    systems = []
    packing = make_packing(config.N, config.phi, seed=config.seed)
    for switched in (False, True):
        system = make_system(config, packing.position, packing.radius, packing.box_length)
        if switched:
            system.flags[0][flag] = True
            system.params[0][param] = value
        InertialVerlet().prepare(system)
        InertialVerlet().advance(system, 3000, 0.1)
        systems.append(system)
    return systems


@pytest.mark.parametrize("flag,param,setting", [
    ("repulsion", "f_r", {"f_r": 0.0}),
    ("friction", "mu_p", {"mu_p": 0.0}),
    ("activity", "f_a", {"f_a": 0.0}),
    ("rotation", "rotation_scale", {"lubrication_rotation": False}),
])
def test_skipping_a_force_type_changes_nothing_else(flag, param, setting):
    config = SimulationConfig(**{**SMALL, "phi": 0.56, **setting})
    skipped, general = _advance_pair(config, flag, param, 0.0)
    assert not skipped.flags[0][flag] and general.flags[0][flag]
    for name in ("pos", "vel", "omega", "force", "torque"):
        np.testing.assert_array_equal(getattr(skipped, name), getattr(general, name))
    np.testing.assert_array_equal(skipped.stress, general.stress)
    if flag == "friction":
        # the frictionless run never touched the history arrays
        assert not skipped.nlist.xi.any() and not skipped.nlist.sliding.any()


def test_cli_simulate_writes_a_valid_run_file(tmp_path, capsys):
    from data_schema import read_dataset
    from scalingrheo.cli import main

    toml = tmp_path / "run.toml"
    toml.write_text("N = 40\nseed = 4\nsample_every = 0.01\n")
    out = tmp_path / "run.nc"
    code = main(["simulate", str(toml), "--phi", "0.5", "--f-r", "2", "--sigma-a-star", "0.1", "--strain", "0.01",
                 "-o", str(out), "--checkpoint", str(tmp_path / "c.npz"), "--no-progress"])
    assert code == 0
    ds = read_dataset(out)
    assert ds.attrs["N"] == 40 and ds.attrs["f_r"] == 2.0
    assert ds.attrs["sigma_a_star"] == pytest.approx(0.1)
    assert "eta_r" in capsys.readouterr().out
    # an existing checkpoint without --resume is an error that says what to do
    code = main(["simulate", str(toml), "--phi", "0.5", "--f-r", "2", "--strain", "0.01", "-o", str(out),
                 "--checkpoint", str(tmp_path / "c.npz"), "--no-progress"])
    assert code == 2 and "--resume" in capsys.readouterr().err


DENSE = dict(N=40, phi=0.58, f_r=2.0, strain=0.02, sample_every=0.01)
"""A dense state point: its clamped lubricated pairs make the default dt half the stability limit
of the explicit step (at phi = 0.5 the same multiple of dt is still stable)."""


@pytest.mark.parametrize("multiple", [2, 3, 5])
def test_a_time_step_above_the_stability_limit_stops_the_run_early(multiple):
    config = SimulationConfig(**DENSE, seed=4)
    unstable = config.replace(dt=multiple * config.max_time_step)
    with pytest.raises(SimulationError) as err:
        simulate(unstable, progress=False)
    text = str(err.value)
    for needed in ("strain", "phi = 0.58", "dt = ", "smaller dt", "particle"):
        assert needed in text
    # it stops within the first sample, long before the end of the run
    strain = float(text.split("at strain ")[1].split()[0].rstrip(";"))
    assert strain < config.sample_every


@pytest.mark.parametrize("phi, f_r", [(0.56, 0.0), (0.56, 90.0), (0.45, 800.0)])
def test_a_larger_stokes_number_buys_a_larger_step_but_never_softer_default_contacts(phi, f_r):
    # The free stiffness of the explicit step scales as 1/St; above St = 0.01 the default holds the
    # St = 0.01 contacts, because softer ones inflate eta_r on the frictional branch (+36-47 % at
    # St = 0.03, N = 1000, docs/benchmarks/time_to_accuracy.md).
    reference = SimulationConfig(phi=phi, N=100, f_r=f_r, stokes_number=0.01)
    previous_dt = reference.max_time_step
    for st in (0.02, 0.03, 0.1, 1.0):
        config = reference.replace(stokes_number=st)
        assert config.normal_stiffness >= reference.normal_stiffness
        assert config.max_time_step > previous_dt          # still cheaper per strain
        # the spring limit at these contacts now bounds dt: 0.1 sqrt(m_red / k_n)
        assert config.max_time_step <= 0.1 * math.sqrt(0.5 * config.small_mass / config.normal_stiffness) * (1 + 1e-12)
        previous_dt = config.max_time_step
    # below St = 0.01 the free stiffness grows as 1/St (it costs nothing: the lubrication limit binds)
    small = reference.replace(stokes_number=0.005)
    assert small.normal_stiffness == pytest.approx(2 * reference.normal_stiffness, rel=1e-9) \
        or small.normal_stiffness == pytest.approx(small.force_scale / 0.001, rel=1e-9)


@pytest.mark.parametrize("seed", [0, 1, 2, 3])
def test_the_default_time_step_does_not_trip_the_instability_check(seed):
    ds = simulate(SimulationConfig(**DENSE, seed=seed), progress=False)
    assert ds.sizes["time"] == 2 and np.isfinite(ds["eta_r"]).all()


def test_cli_refuses_an_unstable_time_step_in_one_line_and_writes_nothing(tmp_path, capsys):
    from scalingrheo.cli import main

    config = SimulationConfig(**DENSE, seed=4)
    out = tmp_path / "run.nc"
    code = main(["simulate", "--phi", "0.58", "--N", "40", "--f-r", "2", "--strain", "0.02", "--seed", "4",
                 "--dt", repr(3 * config.max_time_step), "-o", str(out), "--no-progress"])
    err = capsys.readouterr().err
    assert code == 2 and "unstable" in err and len(err.strip().splitlines()) == 1
    assert not out.exists()


@pytest.mark.parametrize("options,named", [
    (["--strain", "0.001"], "the smallest strain is 0.01"),
    (["--strain", "0.015"], "nearest allowed are 0.01 and 0.02"),
    # the option types of the command line refuse these before a configuration is built (the configuration's own
    # checks, for the same values from a TOML file or Python, are tested above)
    (["--strain", "inf"], "--strain: inf is out of range"),
    (["--gamma-dot-star", "0"], "--gamma-dot-star: 0 is out of range"),
    (["--gamma-dot-star", "nan"], "--gamma-dot-star: 'nan' is not a number"),
    (["--sample-every", "nan"], "--sample-every: 'nan' is not a number"),
])
def test_cli_refuses_a_bad_strain_or_rate_in_one_line(tmp_path, capsys, options, named):
    from scalingrheo.cli import main

    out = tmp_path / "run.nc"
    code = main(["simulate", "--phi", "0.5", "--N", "40", "-o", str(out), "--no-progress", *options])
    err = capsys.readouterr().err
    assert code == 2 and named in err and len(err.strip().splitlines()) == 1
    assert not out.exists()


def test_a_run_ends_exactly_at_the_strain_asked():
    ds = simulate(SimulationConfig(**{**SMALL, "strain": 0.03}), progress=False)
    np.testing.assert_allclose(ds["strain"].values[-1], 0.03, rtol=1e-12)


def test_the_integrator_registry_is_the_one_list_of_names():
    from simulator import config as config_module
    from simulator.integrators import INTEGRATORS, integrator_class, integrator_for
    from simulator.integrators.base import Integrator

    assert config_module.INTEGRATORS is INTEGRATORS
    for name in INTEGRATORS:
        cls = integrator_class(name)
        assert issubclass(cls, Integrator) and cls.name == name
        assert isinstance(integrator_for(name), cls)
    with pytest.raises(ValueError, match="integrator = 'leapfrog'"):
        SimulationConfig(phi=0.5, integrator="leapfrog")


@pytest.mark.parametrize("settings,named", [
    ({"strain": math.inf}, "strain = inf"),
    ({"strain": 0.001}, "the smallest strain is 0.01"),
    ({"sample_every": math.nan}, "sample_every = nan"),
])
def test_the_configuration_refuses_what_the_command_line_would(settings, named):
    # a TOML file or a Python caller reaches SimulationConfig without the command line's option types
    with pytest.raises(ConfigError, match=re.escape(named)) as info:
        SimulationConfig(**{**SMALL, **settings})
    assert len(str(info.value).splitlines()) == 1 and info.value.problems


@pytest.mark.parametrize("gamma_dot_star", [0.0, -1.0, math.nan])
def test_a_rate_that_is_not_positive_is_refused(gamma_dot_star):
    from simulator.config import repulsion_for_gamma_dot_star

    with pytest.raises(ConfigError, match="gamma_dot_star"):
        repulsion_for_gamma_dot_star(gamma_dot_star)


def test_a_cold_kernel_cache_is_said_before_the_first_run(tmp_path, monkeypatch, capsys):
    from simulator import kernel_cache

    assert kernel_cache.is_cold(tmp_path)
    (tmp_path / "sub").mkdir()
    (tmp_path / "sub" / "forces.pair_forces-10.py311.nbi").write_bytes(b"")
    assert not kernel_cache.is_cold(tmp_path)
    config = SimulationConfig(**{**SMALL, "strain": 0.01})
    for cold in (True, False):
        monkeypatch.setattr(kernel_cache, "is_cold", lambda cold=cold: cold)
        simulate(config, progress=True)
        said = "compiling the simulator's kernels" in capsys.readouterr().err
        assert said == cold
