"""Model mismatch: a recording's D1 standard deviation is biased as its simulation's is, believing the same model.

The experiment: FRA class 5, 3 % noise, the 17 masses, inertias, stiffnesses and dampings
drawn 5 % off (the truth simulated with the drawn ones); the same noisy simulation inferred
as it is (known flat start) and written, read back and inferred as a line's segment
(unknown start, its first 60 m settling). The oracle is the simulated truth: the bias is
the mean over 200 m segments of the inferred D1 (3-25 m) standard deviation minus the
truth's, over the stretch both paths infer.

A simulation is inferred by default with the model that made it (its attrs): no mismatch
at all. A recording carries no model, and a line believes its settings' (railmc's
defaults). Compared so, the recording path once read D1 0.07-0.10 mm low where the
simulation read it 0.005 mm low, which looked like a bias of the recording path. Believing
the same model, the two paths agree within 0.02 mm, on 1 km to a few micrometres: the bias
is the mismatch's.
Measured on 1 km, draws 7 and 8 (mm): the simulation with its own model +0.001 and +0.001,
with the believed (nominal) one -0.084 and -0.057; the recording in one solve -0.086 and
-0.058, as a line of two 600 m segments -0.089 and -0.061; at 0 % the three read +0.001,
-0.000 and -0.003. Draw 7's bias is that of two stiffnesses alone (on 400 m): with every other
property believed right, ks (6.7 % stiffer than believed) reads D1 0.053 mm lower, kpw (5 % softer)
0.040 mm lower; none of the other 15 moves it by more than 0.007 mm.

The recording's prior weight is 1.5 to 5.5 times the simulation's, but not for the mismatch
(the drawn model's weight is within 15 % of the nominal's, its noise estimate within 1 %):
see :func:`railmc.inference.least_squares.search_problem`. With the simulation's weight the
recording's bias moves by 1 micrometre (1 km, draw 7: -0.0857 to -0.0848 mm).
"""
import numpy as np
import pytest
import xarray as xr

import railmc
from railmc.params import TrackParams, VehicleParams
from railmc.studies.line import LineSettings, infer_segment, plan_segments

LENGTH = 300.0
PROFILE_SEED = 3
NOISE = 0.03
#: the properties drawn: every mass, inertia, stiffness and damping (not the lengths nor the rail's section)
PROPERTIES = ("mw", "mb", "mv", "Ib", "Iv", "kpw", "cpw", "ks", "cs", "kp", "cp", "ms", "kba", "cba", "mba", "ksb",
              "csb")
DRAW = 7  # a draw whose mismatch reads D1 low: ks 6.7 % stiffer and kpw 5 % softer than believed
#: the experiment's tolerance on the two paths' D1-std bias (m)
PATHS_AGREE = 2e-5


def d1_std_bias(x, inferred, truth, stretch) -> float:
    """Mean over 200 m segments of the inferred D1 std minus the truth's, both over ``stretch`` alone (m)."""

    def d1_std(values):
        profile = xr.DataArray(np.where(stretch, values, np.nan), dims="scan", coords={"x": ("scan", x)})
        return railmc.track_quality(profile, segment_length=200.0)["D1_std"].values

    return float(np.mean(d1_std(inferred) - d1_std(truth)))


@pytest.fixture(scope="module")
def bias(tmp_path_factory):
    """300 m of FRA class 5 simulated with the drawn car and track, 3 % noise; its D1-std bias three ways (m)."""
    believed_vehicle, believed_track = VehicleParams(), TrackParams()
    vehicle, track, _ = railmc.perturb(believed_vehicle, believed_track, 0.05, properties=PROPERTIES, seed=DRAW)
    sim = railmc.simulate(railmc.fra_profile(LENGTH, track_class=5, seed=PROFILE_SEED), vehicle=vehicle, track=track)
    noisy = railmc.add_noise(sim, NOISE, seed=1)
    x = sim["x"].values
    path = railmc.write_recording(noisy, tmp_path_factory.mktemp("mismatch") / "recording.parquet")
    recording = railmc.read_recording(path, spacing=float(np.mean(np.diff(x))))
    assert recording.sizes["scan"] == x.size  # the recording's scans are the simulation's
    settings = LineSettings(vehicle=believed_vehicle, track=believed_track)
    plan = plan_segments(recording["x"].values, settings.segment_length, settings.overlap, settings.settling)
    assert plan.n_segments == 1
    profiles = {
        "recording": infer_segment(recording, settings, plan, 0)["profile"],  # what a line's worker does with it
        "simulation": railmc.infer(noisy, vehicle=believed_vehicle, track=believed_track)["inferred_profile"].values,
        "own model": railmc.infer(noisy)["inferred_profile"].values,  # the default: the model that made it
    }
    stretch = (x >= 0.0) & (x <= LENGTH) & np.all([np.isfinite(p) for p in profiles.values()], axis=0)
    return {name: d1_std_bias(x, p, sim["profile"].values, stretch) for name, p in profiles.items()}


def test_a_recording_reads_d1_as_its_simulation_does_believing_the_same_model(bias):
    # measured (mm): recording -0.0848, simulation -0.0806 (on 1 km, two draws: 0.0014-0.0046 apart)
    assert abs(bias["recording"] - bias["simulation"]) < PATHS_AGREE, bias


def test_the_bias_under_mismatch_is_the_models_not_the_recordings(bias):
    # believing the model that made it the simulation reads D1 nearly right (measured -0.0123 mm; on 1 km
    # +0.001) ...
    assert abs(bias["own model"]) < 2e-5, bias
    # ... the drawn model's mismatch reads it 0.08 mm low whichever path (measured -0.081 and -0.085): set against
    # the simulation inferred with its own model, as the experiment once was, the recording fails the tolerance
    assert bias["simulation"] < -6e-5 and bias["recording"] < -6e-5, bias
    assert abs(bias["recording"] - bias["own model"]) > 3 * PATHS_AGREE, bias
