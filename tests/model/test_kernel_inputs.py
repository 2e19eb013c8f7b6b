"""The model's grouped kernel arrays against the sparse matrices they are made from."""
import numpy as np
import pytest

from railmc.kernels import VTIInputs, scheme_coefficients
from railmc.kernels.vti import LAW_HERTZ, LAW_LINEAR
from railmc.model.coupled import VTIModel
from railmc.model.irregularity import fra_profile
from railmc.params import ContactParams, SimulationParams
from railmc.simulation import prepare_run, resolve_params


def model(contact=None, **sim_overrides):
    """The model of a short profile's run."""
    vehicle, track, contact, sim = resolve_params(None, None, contact, SimulationParams(**sim_overrides))
    run = prepare_run(fra_profile(4.0, track_class=4, seed=2), vehicle, track, contact, sim)
    return VTIModel(run.layout, vehicle, track, contact, sim)


def from_diagonals(offsets, diags):
    """The dense matrix of its non-zero diagonals: ``A[i, i + k] = diags[d, i]`` for ``k = offsets[d]``."""
    n = diags.shape[1]
    dense = np.zeros((n, n))
    for k, d in zip(offsets, diags):
        i = np.arange(max(0, -k), min(n, n - k))
        dense[i, i + k] = d[i]
    return dense


@pytest.mark.parametrize("overrides", [{}, {"integrator": "newmark", "substeps": 3}])
def test_kernel_inputs_hold_the_effective_stiffness_of_the_scheme(overrides):
    m = model(**overrides)
    inputs = m.kernel_inputs
    sim = m.sim
    co = scheme_coefficients(sim.integrator, sim.dt / sim.substeps, sim.theta)
    assert np.array_equal(inputs.scheme.coefficients, co) and inputs.scheme.substeps == sim.substeps
    c1, c3 = co[2], co[5]
    track = inputs.track
    np.testing.assert_allclose(from_diagonals(track.m_offsets, track.m_diagonals), m.Mt.toarray(), rtol=0, atol=0)
    np.testing.assert_allclose(from_diagonals(track.c_offsets, track.c_diagonals), m.Ct.toarray(), rtol=0, atol=0)
    # the upper banded factor U of K^ = U^T U, rebuilt dense
    bw = track.chol_ab.shape[0] - 1
    n = track.chol_ab.shape[1]
    U = np.zeros((n, n))
    for k in range(bw + 1):
        U += np.diag(track.chol_ab[bw - k, k:], k)
    effective = (m.Kt + c1 * m.Mt + c3 * m.Ct).toarray()
    np.testing.assert_allclose(U.T @ U, effective, rtol=1e-10, atol=1e-10 * np.abs(effective).max())
    np.testing.assert_allclose(track.chol_diag_inv, 1.0 / np.diag(U), rtol=1e-15)
    vehicle = inputs.vehicle
    np.testing.assert_allclose(vehicle.effective_inverse @ (m.Kv + c1 * m.Mv + c3 * m.Cv), np.eye(10), atol=1e-9)
    assert np.array_equal(vehicle.record_dofs, m.record_dofs)
    assert m.kernel_inputs is inputs  # made once


@pytest.mark.parametrize("law", ["linear", "hertz"])
def test_homogeneous_inputs_drop_every_load_but_share_the_matrices(law):
    m = model(ContactParams(law=law))
    inputs = m.kernel_inputs
    assert inputs.contact.law == (LAW_HERTZ if law == "hertz" else LAW_LINEAR)
    assert (inputs.contact.hertz_d0 > 0) == (law == "hertz")
    assert np.abs(inputs.loads.gravity).max() > 0 and np.abs(inputs.loads.node_static).max() > 0
    zero = inputs.homogeneous()
    assert isinstance(zero, VTIInputs)
    for name, array in zip(zero.loads._fields, zero.loads):
        assert array.shape == getattr(inputs.loads, name).shape and not array.any(), name
    assert zero.contact.hertz_d0 == 0.0 and zero.contact.k_hertz == inputs.contact.k_hertz
    # the same track arrays: the inverse-column cache filled by one run serves the other
    assert all(a is b for a, b in zip(zero.track, inputs.track))
    assert zero.motion is inputs.motion and zero.vehicle is inputs.vehicle and zero.scheme is inputs.scheme
