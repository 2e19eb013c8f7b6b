"""The recording path: LoggerParams, its filter as an operator in time, log_channels and the file round trip.

Oracles: scipy.signal's own filters of the same Butterworth design in transfer-function form
(``lfilter`` of ``butter(..., output="ba")``, not the second-order sections railmc runs), the
adjoint's defining identity, and hand-written files.
"""
import json

import numpy as np
import pytest
from scipy.signal import butter, filtfilt, lfilter

import railmc
from railmc import LoggerParams
from railmc.errors import DataFileError
from railmc.model.logger import (
    anti_alias_sos,
    causal_filter,
    causal_filter_adjoint,
    drift_sos,
    logger_pass,
    model_filter,
)
from railmc.params import DRIFT_ORDER

DT = 0.002


def test_logger_params_check_their_fields_naming_the_allowed_values():
    with pytest.raises(ValueError, match=r"filter must be one of \['butterworth', 'none'\], got 'bessel'"):
        LoggerParams(filter="bessel")
    with pytest.raises(ValueError, match=r"phase must be one of \['causal', 'zero-phase'\]"):
        LoggerParams(phase="acausal")
    with pytest.raises(ValueError, match=r"drift must be one of \['high-pass', 'none'\]"):
        LoggerParams(drift="trend")
    with pytest.raises(ValueError, match="cutoff_hz must be > 0"):
        LoggerParams(cutoff_hz=0.0)
    with pytest.raises(ValueError, match="below half the sample_rate"):
        LoggerParams(cutoff_hz=300.0, sample_rate=500.0)
    with pytest.raises(ValueError, match="unknown field"):
        LoggerParams.from_dict({"cut_off": 100.0})
    with pytest.raises(ValueError, match="'field=value' pairs"):
        LoggerParams.from_text("order 4")


def test_logger_params_round_trip_through_text_toml_and_dict(tmp_path):
    logger = LoggerParams(order=2, cutoff_hz=80.0, sample_rate=500.0, quantisation_step=6e-4, drift="none")
    assert LoggerParams.from_text(logger.to_text()) == logger
    assert LoggerParams.from_dict(logger.to_dict()) == logger
    path = tmp_path / "logger.toml"
    path.write_text("[logger]\norder = 2\ncutoff_hz = 80.0\nsample_rate = 500.0\nquantisation_step = 6e-4\n"
                    "drift = \"none\"\n")
    assert LoggerParams.from_toml(path) == logger


def test_the_anti_alias_filter_is_scipy_s_butterworth_run_from_rest():
    logger = LoggerParams(order=4, cutoff_hz=100.0)
    rng = np.random.default_rng(1)
    x = rng.standard_normal((3, 500))
    b, a = butter(4, 100.0, fs=1.0 / DT)
    np.testing.assert_allclose(causal_filter(anti_alias_sos(logger, DT), x, axis=-1), lfilter(b, a, x, axis=-1),
                               rtol=0, atol=1e-12)
    # its delay at low frequencies: a 4th-order Butterworth's group delay 2.6131 / (2 pi fc) (4.16 ms at 100 Hz)
    t = np.arange(4000) * DT
    slow = np.sin(2 * np.pi * 2.0 * t)
    out = causal_filter(anti_alias_sos(logger, DT), slow)
    lag = np.argmax(np.correlate(out[1000:3000], slow[1000:3000], "full")) - 1999
    assert lag * DT == pytest.approx(2.6131 / (2 * np.pi * 100.0), abs=DT)


def test_the_filter_s_adjoint_is_its_transpose():
    sos = np.concatenate([model_filter(LoggerParams(), DT, 36.0), drift_sos(LoggerParams(), DT, 36.0)])
    assert sos.shape == (2 + DRIFT_ORDER // 2, 6)  # the anti-alias low-pass and the drift high-pass
    rng = np.random.default_rng(2)
    x, y = rng.standard_normal((2, 4, 700, 3))
    lhs = float(np.sum(causal_filter(sos, x, axis=-2) * y))
    rhs = float(np.sum(x * causal_filter_adjoint(sos, y, axis=-2)))
    assert lhs == pytest.approx(rhs, rel=1e-12)
    # the matrix of the filter on a short run is lower triangular: causal
    eye = np.eye(50)
    F = causal_filter(sos, eye, axis=0)
    assert np.allclose(np.triu(F, 1), 0.0)
    np.testing.assert_allclose(causal_filter_adjoint(sos, eye, axis=0), F.T, rtol=0, atol=1e-15)


def test_the_drift_high_pass_takes_a_bias_and_a_ramp_to_zero():
    speed = 36.0
    sos = drift_sos(LoggerParams(), DT, speed)
    b, a = butter(DRIFT_ORDER, speed / LoggerParams().drift_wavelength, btype="high", fs=1.0 / DT)
    n = 30000  # 60 s
    t = np.arange(n) * DT
    ramp = 0.02 + 1e-3 * t
    np.testing.assert_allclose(causal_filter(sos, ramp), lfilter(b, a, ramp), rtol=0, atol=1e-12)
    assert abs(causal_filter(sos, ramp)[-1]) < 1e-6
    assert model_filter(LoggerParams(filter="none", drift="none"), DT, speed) is None


def test_a_zero_phase_logger_is_refused_by_the_model_naming_what_is():
    with pytest.raises(ValueError, match="phase='zero-phase' is not modelled"):
        model_filter(LoggerParams(phase="zero-phase"), DT, 36.0)
    with pytest.raises(ValueError, match="below the steps' Nyquist rate 250 Hz"):
        anti_alias_sos(LoggerParams(cutoff_hz=260.0), DT)


def test_the_logger_filters_then_quantises():
    rng = np.random.default_rng(3)
    x = rng.standard_normal(800)
    b, a = butter(2, 60.0, fs=1.0 / DT)
    q = 1e-3
    causal = logger_pass(x, LoggerParams(order=2, cutoff_hz=60.0, quantisation_step=q), DT)
    np.testing.assert_allclose(causal, q * np.round(lfilter(b, a, x) / q), rtol=0, atol=1e-12)
    assert np.allclose(causal / q, np.round(causal / q))
    zero = logger_pass(x, LoggerParams(order=2, cutoff_hz=60.0, phase="zero-phase"), DT)
    np.testing.assert_allclose(zero, filtfilt(b, a, x), rtol=0, atol=1e-10)


@pytest.fixture(scope="module")
def simulation():
    return railmc.simulate(railmc.fra_profile(4.0, track_class=4, seed=1))


def test_log_channels_passes_every_channel_through_the_logger(simulation):
    logger = LoggerParams(order=2, cutoff_hz=60.0)
    logged = railmc.log_channels(simulation, logger)
    b, a = butter(2, 60.0, fs=1.0 / DT)
    for name in ("bogie_acceleration", "axle_box_acceleration_1", "bogie_pitch_rate"):
        np.testing.assert_allclose(logged[name].values, lfilter(b, a, simulation[name].values), rtol=0,
                                   atol=1e-12 * np.abs(simulation[name].values).max())
    assert LoggerParams.from_dict(json.loads(logged.attrs["logger"])) == logger
    assert "logger" not in simulation.attrs
    with pytest.raises(ValueError, match="logged already"):
        railmc.log_channels(logged, logger)
    with pytest.raises(ValueError, match="sample_rate must be the simulation's rate 1 / sim.dt = 500 Hz"):
        railmc.log_channels(simulation, LoggerParams(sample_rate=1000.0))


@pytest.mark.parametrize("suffix", [".csv", ".nc", ".parquet"])
def test_a_logged_simulation_s_recording_states_its_logger_and_is_read_back_with_it(simulation, tmp_path, suffix):
    logger = LoggerParams(order=2, cutoff_hz=60.0, sample_rate=500.0)
    path = railmc.write_recording(railmc.log_channels(simulation, logger), tmp_path / f"r{suffix}")
    rec = railmc.read_recording(path)
    assert LoggerParams.from_dict(json.loads(rec.attrs["logger"])) == logger
    other = LoggerParams(cutoff_hz=90.0)
    again = railmc.read_recording(path, logger=other)  # logger= replaces the file's
    assert LoggerParams.from_dict(json.loads(again.attrs["logger"])) == other
    assert again.attrs["logger_source"] == "logger="


def test_a_recording_without_logger_settings_has_none_and_a_wrong_rate_is_refused(simulation, tmp_path):
    path = railmc.write_recording(simulation, tmp_path / "r.csv")
    assert "logger" not in railmc.read_recording(path).attrs
    assert "# logger:" not in path.read_text()
    with pytest.raises(DataFileError, match="sample_rate 1000 Hz .* is not the file's 500 Hz"):
        railmc.read_recording(path, logger={"sample_rate": 1000.0})
    text = path.read_text().replace("# units:", "# logger: order=2; cutoff_hz=sixty\n# units:", 1)
    bad = tmp_path / "bad.csv"
    bad.write_text(text)
    with pytest.raises(DataFileError, match=r"bad.csv:2: LoggerParams.cutoff_hz must be a number"):
        railmc.read_recording(bad)


def test_a_line_store_s_fingerprint_takes_the_recording_s_logger(simulation, tmp_path):
    from railmc.studies.line import LineSettings, line_fingerprint

    path = railmc.write_recording(simulation, tmp_path / "r.csv")
    settings = LineSettings(segment_length=200.0, settling=30.0)
    plain = railmc.read_recording(path)
    logged = railmc.read_recording(path, logger=LoggerParams())
    other = railmc.read_recording(path, logger=LoggerParams(cutoff_hz=90.0))
    prints = {line_fingerprint(rec, settings) for rec in (plain, logged, other)}
    assert len(prints) == 3
    assert line_fingerprint(railmc.read_recording(path), settings) == line_fingerprint(plain, settings)
