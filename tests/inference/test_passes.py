"""Repeated passes of one line: the shift's adjoint, the alignment, the joint solve against a dense oracle, the comb.

Oracles independent of the code under test: numpy's interpolation for the shift (each grid
point's hat function read by ``np.interp``), numpy's ``lstsq`` of the stacked weighted system
for the joint solve, a known offset and scale laid on a profile for the alignment, and the
simulated truth for the comb.
"""
import numpy as np
import pytest
import xarray as xr

import railmc
from railmc.inference.least_squares import prior_precision
from railmc.inference.passes import (
    align_passes,
    joint_least_squares,
    joint_weight,
    shift_matrix,
    single_pass,
)
from railmc.params import LSParams
from railmc.quality.filters import band_pass

#: Two passes of one FRA class 4 line: (axle spacing Lb (m), speed (km/h), where the recording starts (m)).
PASSES = ((3.0, 150.0, 20.0), (2.5, 130.0, 31.37))
LENGTH = 130.0  # m each
LINE = 200.0  # m simulated


def recordings_of(profile, passes, length, tmp, noise=0.03):
    """Each pass simulated over the profile by its own car, cut at its start and read back as a recording."""
    recs, starts = [], []
    truth = None
    for i, (lb, kmh, cut) in enumerate(passes):
        sim = railmc.simulate(profile, vehicle=railmc.VehicleParams(Lb=lb),
                              sim=railmc.SimulationParams(speed=kmh / 3.6))
        noisy = railmc.add_noise(sim, noise, seed=200 + i)
        x = sim["x"].values
        a, b = (int(k) for k in np.searchsorted(x, [cut, cut + length]))
        path = railmc.write_recording(noisy.isel(scan=slice(a, b)), tmp / f"pass{i}.csv")
        recs.append(railmc.read_recording(path))
        starts.append(float(x[a]))
        truth = (x, sim["profile"].values)
    return recs, starts, truth


@pytest.fixture(scope="module")
def two_passes(tmp_path_factory):
    profile = railmc.fra_profile(LINE, track_class=4, seed=3)
    return recordings_of(profile, PASSES, LENGTH, tmp_path_factory.mktemp("passes"))


def test_the_shift_interpolates_as_numpy_does_and_its_transpose_is_its_adjoint():
    rng = np.random.default_rng(1)
    grid_start, spacing, n = -3.0, 0.25, 41
    positions = np.sort(rng.uniform(grid_start, grid_start + (n - 1) * spacing, 57))
    positions[0], positions[-1] = grid_start, grid_start + (n - 1) * spacing  # both ends inside
    S = shift_matrix(positions, grid_start, spacing, n)
    grid = grid_start + spacing * np.arange(n)
    oracle = np.stack([np.interp(positions, grid, np.eye(n)[k]) for k in range(n)], axis=1)
    np.testing.assert_allclose(S.toarray(), oracle, rtol=0, atol=1e-12)
    x, y = rng.standard_normal(n), rng.standard_normal(positions.size)
    assert abs(float((S @ x) @ y) - float(x @ (S.T @ y))) <= 1e-12 * np.linalg.norm(x) * np.linalg.norm(y)
    with pytest.raises(ValueError, match="outside the grid"):
        shift_matrix([grid_start - 0.1], grid_start, spacing, n)


def test_alignment_recovers_a_known_offset_and_scale():
    """Pass B starts 60 m further on and its odometer reads 0.2 % short: x_first = 60 + 1.002 x_B."""
    profile = railmc.fra_profile(900.0, track_class=4, seed=7)
    chainage, values = profile["x"].values, profile.values
    rng = np.random.default_rng(2)
    x_a = np.arange(0.0, 600.0, 0.08)
    a = np.interp(x_a + 50.0, chainage, values) + 2e-5 * rng.standard_normal(x_a.size)
    x_b = np.arange(0.0, 650.0, 0.07)
    b = np.interp(110.0 + 1.002 * x_b, chainage, values) + 2e-5 * rng.standard_normal(x_b.size)
    found = align_passes([(x_a, a), (x_b, b)])
    assert found.offset[0] == 0.0 and found.scale[0] == 1.0
    assert abs(found.offset[1] - 60.0) < 0.02, found.offset
    assert abs(found.scale[1] - 1.002) < 5e-5, found.scale
    assert found.correlation[1] > 0.95
    assert 480.0 < found.overlap[1] < 545.0  # the first's 540 m from 60 m on, less the filter's and windows' margins
    # a profile of other track does not overlap
    other = railmc.fra_profile(900.0, track_class=4, seed=8)
    c = np.interp(x_b + 110.0, other["x"].values, other.values)
    with pytest.raises(ValueError, match="pass 1 does not overlap the first"):
        align_passes([(x_a, a), (x_b, c)])


def test_the_joint_solve_equals_the_stacked_weighted_least_squares(tmp_path):
    """Two short passes, conjugate gradients and the dense solver against numpy's lstsq of the stacked system.

    Started at rest (no open start's unknowns), 30 m each: few enough unknowns for every pass's dense G.
    """
    profile = railmc.fra_profile(100.0, track_class=4, seed=5)
    recs, starts, _ = recordings_of(profile, ((3.0, 150.0, 10.0), (2.5, 120.0, 14.3)), 30.0, tmp_path)
    settings = LSParams(posterior_samples=64)
    passes = [single_pass(r, railmc.VehicleParams(Lb=lb), settling=2.0, start="rest", settings=settings)
              for r, lb in zip(recs, (3.0, 2.5))]
    offsets = [0.0, starts[1] - starts[0]]
    dx = passes[0].spacing
    mapped = [o + p.positions for p, o in zip(passes, offsets)]
    lo, hi = min(m.min() for m in mapped), max(m.max() for m in mapped)
    grid = lo + dx * np.arange(int(np.ceil((hi - lo) / dx)) + 1)
    shifts = [shift_matrix(m, grid[0], dx, grid.size) for m in mapped]
    Q, _ = prior_precision(settings, grid.size, dx, False, "open")
    lam, q = joint_weight(passes, dx)
    assert q.shape == (2,) and np.all(q > 0)
    noise = [p.result.noise_std for p in passes]
    # the oracle: every pass's rows weighed by 1 / its noise, the prior's rows sqrt(lam) L with Q = L^T L
    Qd = np.zeros((grid.size, grid.size))
    for k in range(3):
        d = Q[2 - k, k:]
        Qd[np.arange(grid.size - k), np.arange(k, grid.size)] = d
        Qd[np.arange(k, grid.size), np.arange(grid.size - k)] = d
    L = np.linalg.cholesky(Qd).T
    rows, right = [np.sqrt(lam) * L], [np.zeros(grid.size)]
    for p, m, s in zip(passes, mapped, noise):
        S = np.stack([np.interp(m, grid, np.eye(grid.size)[k]) for k in range(grid.size)], axis=1)
        w = np.repeat(1.0 / s, p.response.n_steps)
        rows.append(w[:, None] * (p.response.dense() @ S))
        right.append(w * (p.data - p.response.offset()).ravel())
    A, b = np.concatenate(rows), np.concatenate(right)
    oracle = np.linalg.lstsq(A, b, rcond=None)[0]
    oracle_std = np.sqrt(np.diag(np.linalg.inv(A.T @ A)))
    dense = joint_least_squares(passes, shifts, noise, Q, lam, solver="dense", settings=settings)
    np.testing.assert_allclose(dense.estimate, oracle, rtol=0, atol=1e-8 * np.abs(oracle).max())
    np.testing.assert_allclose(dense.std, oracle_std, rtol=1e-6)
    tight = LSParams(posterior_samples=64, varying_tolerance=1e-10)
    cg = joint_least_squares(passes, shifts, noise, Q, lam, settings=tight, spacings=[1.0, passes[1].spacing / dx])
    assert cg.converged and cg.iterations <= 40, (cg.iterations, cg.stopped_short)
    assert np.max(np.abs(cg.estimate - oracle)) <= 1e-6 * np.abs(oracle).max()


def test_one_pass_alone_the_joint_solve_is_the_single_solve(tmp_path):
    """With one pass on its own unknowns (S = I), the pooled weight is its own: the same estimate and std."""
    profile = railmc.fra_profile(100.0, track_class=4, seed=6)
    recs, _, _ = recordings_of(profile, ((3.0, 150.0, 10.0),), 40.0, tmp_path)
    settings = LSParams(posterior_samples=64, varying_tolerance=1e-10)
    alone = single_pass(recs[0], settling=5.0, settings=settings)
    n = alone.response.n_unknowns
    dx = alone.spacing
    S = shift_matrix(alone.positions, alone.positions[0], dx, n)
    np.testing.assert_allclose(S.toarray(), np.eye(n), atol=1e-9)
    Q, _ = prior_precision(settings, n, dx, False, "open")
    lam, _ = joint_weight([alone], dx)
    joint = joint_least_squares([alone], [S], [alone.result.noise_std], Q, lam, settings=settings)
    scale = np.abs(alone.result.estimate).max()
    assert np.max(np.abs(joint.estimate - alone.result.estimate)) <= 1e-6 * scale
    # both the stationary model's posterior (a factored matrix at this size): the same matrix up to s2
    np.testing.assert_allclose(joint.std, alone.result.std, rtol=1e-6)


def test_one_pass_alone_the_joint_draws_spread_as_the_single_pass_draws(tmp_path):
    """Held as FFTs (no factored matrix), both std are the spread of draws of one posterior: the single pass's
    preconditioned by its circulant and start block, the joint's by the joint circulant and its start block."""
    profile = railmc.fra_profile(160.0, track_class=4, seed=6)
    recs, _, _ = recordings_of(profile, ((3.0, 150.0, 10.0),), 100.0, tmp_path)
    settings = LSParams(posterior_samples=64, dense_unknowns=100)
    alone = single_pass(recs[0], settling=5.0, settings=settings)
    assert not alone.result.state.preconditioner.is_dense
    n, dx = alone.response.n_unknowns, alone.spacing
    S = shift_matrix(alone.positions, alone.positions[0], dx, n)
    Q, _ = prior_precision(settings, n, dx, False, "open")
    lam, _ = joint_weight([alone], dx)
    joint = joint_least_squares([alone], [S], [alone.result.noise_std], Q, lam, settings=settings)
    ratio = joint.std / alone.result.std
    # 64 draws each: about 12 % per unknown; stopped at 1e-2 the joint draws fell to 0.1-0.5 over the last fifth
    assert 0.9 < np.median(ratio) < 1.1, np.median(ratio)
    last = ratio[-ratio.size // 5:]
    assert np.median(last) > 0.8, np.median(last)


def test_one_recording_is_inferred_as_infer_infers_it(two_passes):
    """Each pass alone is railmc.infer's least squares; one pass fused with none is the same profile."""
    recs, _, _ = two_passes
    vehicle = railmc.VehicleParams(Lb=2.5)
    fused = railmc.infer_passes([recs[1]], vehicles=vehicle)
    result = railmc.infer(recs[1], vehicle=vehicle)
    x = recs[1]["x"].values
    ok = np.isfinite(result["inferred_profile"].values)
    assert fused["offset"].values.tolist() == [0.0] and fused["scale"].values.tolist() == [1.0]
    expected = result["inferred_profile"].values[ok]
    alone = np.interp(x[ok], fused["x"].values, fused["pass_profile"].values[0])
    np.testing.assert_allclose(alone, expected, rtol=0, atol=1e-10)  # the same solve
    # the joint solve of the same system: the same to conjugate gradients' tolerance
    joint = np.interp(x[ok], fused["x"].values, fused["inferred_profile"].values)
    assert np.max(np.abs(joint - expected)) <= 1e-3 * np.max(np.abs(expected))
    inside = np.isfinite(fused["inferred_profile"].values)
    assert abs(fused["x"].values[inside][0] - 30.0) < 0.1  # the settling, as infer's


def test_two_wheelbases_read_each_others_axle_comb(two_passes):
    """Alone, each pass misses the waves near 2 Lb (6 m and 5 m); fused, the other pass sees them."""
    recs, starts, (x_true, profile_true) = two_passes
    vehicles = [railmc.VehicleParams(Lb=lb) for lb, _, _ in PASSES]
    fused = railmc.infer_passes(recs, vehicles=vehicles, names=["a", "b"], dates=["2026-01-05", "2026-02-05"],
                                ls=LSParams(posterior_samples=32))
    assert np.all(fused["scale"].values == 1.0)  # passes too short for an odometer's scale: held at 1
    assert list(fused["pass"].values) == ["a", "b"] and list(fused["date"].values) == ["2026-01-05", "2026-02-05"]
    assert abs(float(fused["offset"][1]) - (starts[1] - starts[0])) < 0.05
    grid = fused["x"].values
    dx = grid[1] - grid[0]
    actual = np.interp(grid + starts[0], x_true, profile_true)
    both = np.all(np.isfinite(fused["pass_profile"].values), axis=0)
    assert both.sum() * dx > 80.0
    lo, hi = float(fused["pass_start"].max()), float(fused["pass_end"].min())  # where both are settled
    assert abs(grid[both][0] - lo) < dx and abs(grid[both][-1] - hi) < dx

    def band_error(values, band):
        return float(np.std(band_pass((values - actual)[both], dx, band)))

    for i, (lb, _, _) in enumerate(PASSES):
        comb = (0.9 * 2 * lb, 1.1 * 2 * lb)
        alone = band_error(fused["pass_profile"].values[i], comb)
        joint = band_error(fused["inferred_profile"].values, comb)
        assert joint < 0.5 * alone, (lb, joint, alone)
    d1 = [band_error(v, (3.0, 25.0)) for v in (*fused["pass_profile"].values, fused["inferred_profile"].values)]
    assert d1[-1] < 0.6 * min(d1[:-1]), d1
    std = fused["inferred_profile_std"].values[both]
    assert np.all(std > 0) and np.all(std < np.nanmax(fused["pass_profile_std"].values))
    assert fused["noise_std"].dims == ("pass", "channel") and fused.attrs["converged"] == 1


def test_a_pass_at_a_varying_speed_joins_through_its_per_wheel_model(tmp_path):
    """A pass speeding up from 110 to 140 km/h (its preconditioner the per-wheel model) beside one at 150 km/h."""
    profile = railmc.fra_profile(200.0, track_class=4, seed=3)
    recs, starts, vehicles = [], [], []
    for i, (lb, speed, cut) in enumerate(((3.0, 150.0 / 3.6, 20.0), (2.5, railmc.SpeedProfile(
            over="position", at=(0.0, 200.0), speed=(110.0 / 3.6, 140.0 / 3.6)), 31.37))):
        sim = railmc.simulate(profile, vehicle=railmc.VehicleParams(Lb=lb), sim=railmc.SimulationParams(speed=speed))
        x = sim["x"].values
        a, b = (int(k) for k in np.searchsorted(x, [cut, cut + 110.0]))
        path = railmc.write_recording(railmc.add_noise(sim, 0.03, seed=100 + i).isel(scan=slice(a, b)),
                                      tmp_path / f"pass{i}.csv")
        recs.append(railmc.read_recording(path))
        starts.append(float(x[a]))
        vehicles.append(railmc.VehicleParams(Lb=lb))
    fused = railmc.infer_passes(recs, vehicles=vehicles, ls=LSParams(posterior_samples=16))
    assert fused.attrs["converged"] == 1, fused.attrs["convergence_note"]
    assert abs(float(fused["offset"][1]) - (starts[1] - starts[0])) < 0.1
    assert 110.0 / 3.6 < float(fused["speed"][1]) < 140.0 / 3.6
    grid = fused["x"].values
    actual = np.interp(grid + starts[0], sim["x"].values, sim["profile"].values)
    both = np.all(np.isfinite(fused["pass_profile"].values), axis=0)
    for i, lb in enumerate((3.0, 2.5)):
        comb = (0.9 * 2 * lb, 1.1 * 2 * lb)
        alone = float(np.std(band_pass((fused["pass_profile"].values[i] - actual)[both], grid[1] - grid[0], comb)))
        joint = float(np.std(band_pass((fused["inferred_profile"].values - actual)[both], grid[1] - grid[0], comb)))
        assert joint < 0.5 * alone, (lb, joint, alone)


def test_refusals_name_the_field(two_passes):
    recs, _, _ = two_passes
    with pytest.raises(ValueError, match="at least one pass"):
        railmc.infer_passes([])
    with pytest.raises(TypeError, match="recordings must be a list"):
        railmc.infer_passes(recs[0])
    sim = railmc.simulate(railmc.fra_profile(10.0, seed=1))
    with pytest.raises(ValueError, match=r"recordings\[1\] is not a recording"):
        railmc.infer_passes([recs[0], sim])
    extra = recs[1].assign(bogie_pitch_rate=("scan", np.zeros(recs[1].sizes["scan"])))
    with pytest.raises(ValueError, match=r"recordings\[1\] holds the channels \['bogie_acceleration', "
                                         r"'bogie_pitch_rate'\] where recordings\[0\] holds"):
        railmc.infer_passes([recs[0], extra])
    with pytest.raises(ValueError, match=r"recordings\[0\] lacks the channel\(s\) \['bogie_pitch_rate'\]"):
        railmc.infer_passes([recs[0], extra], channels=["bogie_pitch_rate"])
    with pytest.raises(ValueError, match=r"vehicles must hold one VehicleParams per recording \(2\), got 3"):
        railmc.infer_passes(recs, vehicles=[railmc.VehicleParams()] * 3)
    with pytest.raises(ValueError, match=r"weight must be a finite number > 0"):
        railmc.infer_passes(recs, weight=-1.0)
    with pytest.raises(ValueError, match="names must be distinct"):
        railmc.infer_passes(recs, names=["a", "a"])
    with pytest.raises(ValueError, match=r"dates must hold one per recording \(2\), got 1"):
        railmc.infer_passes(recs, dates=["2026-01-01"])
    assert isinstance(recs[0], xr.Dataset)
