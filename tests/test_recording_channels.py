"""A recording of several channels: columns named as railmc's channels, their units, their resampling.

The files are written here with pandas, xarray and pyarrow directly; the oracles are the
acceleration column itself (a channel holding the same samples is resampled to the same
numbers) and the units' factors written by hand (9.81 m s-2 per g).
"""
import numpy as np
import pandas as pd
import pyarrow as pa
import pyarrow.parquet as pq
import pytest
import xarray as xr

import railmc
from railmc import DataFileError, read_recording, write_recording
from railmc.model.vehicle import CHANNELS, sample_variable

G = 9.81
RATE = 400.0  # Hz
SPEED = 40.0  # m/s: 0.1 m per sample; a spacing of 0.13 m makes the grid fall between the samples


def tone(t, f):
    return np.sin(2 * np.pi * f * t)


def logger(n=800):
    """A logger's rows: time, a 7 Hz bounce tone, the speed."""
    t = np.arange(n) / RATE
    return t, tone(t, 7.0), np.full(n, SPEED)


def write_csv(path, columns: dict, units: str):
    with open(path, "w", encoding="utf-8", newline="") as fh:
        fh.write(f"# a logger's comment\n# units: {units}\n")
        pd.DataFrame(columns).to_csv(fh, index=False, lineterminator="\n")
    return path


@pytest.fixture(scope="module")
def several(tmp_path_factory):
    """A CSV with the bounce, two axle boxes (one in g), a pitch channel and a column named as no channel."""
    t, a, v = logger()
    path = tmp_path_factory.mktemp("channels") / "several.csv"
    columns = {"time": t, "acceleration": a, "axle_box_acceleration_3": tone(t, 11.0) / G,
               "axle_box_acceleration_1": a.copy(), "bogie_pitch_acceleration": 0.5 * tone(t, 3.0),
               "gps_latitude": np.full(t.size, 51.5), "speed": v}
    units = ("time=s; acceleration=m s-2; speed=m/s; axle_box_acceleration_1=m/s^2; axle_box_acceleration_3=g; "
             "bogie_pitch_acceleration=rad/s^2; gps_latitude=deg")
    return write_csv(path, columns, units), columns


def test_channel_columns_are_read_resampled_and_kept_as_samples(several):
    path, columns = several
    rec = read_recording(path, spacing=0.13)
    # in railmc's order of channels, the bounce first; the column named as no channel left out and listed
    assert rec.attrs["recording_channels"].split() == ["bogie_acceleration", "bogie_pitch_acceleration",
                                                       "axle_box_acceleration_1", "axle_box_acceleration_3"]
    assert rec.attrs["recording_ignored_columns"] == "gps_latitude"
    assert "gps_latitude" not in rec
    assert "axle_box_acceleration_3=g" in rec.attrs["recording_units"]
    assert "bogie_pitch_acceleration=rad/s^2" in rec.attrs["recording_units"]
    assert rec.attrs["anti_alias"].startswith("Butterworth")  # resampled: the grid is not the samples
    # the same samples as the bounce's, resampled alike: the same numbers
    np.testing.assert_array_equal(rec["axle_box_acceleration_1"].values, rec["bogie_acceleration"].values)
    for name in ("bogie_pitch_acceleration", "axle_box_acceleration_1", "axle_box_acceleration_3"):
        assert rec[name].dims == ("scan",)
        assert rec[name].attrs["units"] == CHANNELS[name][1]
        assert rec[sample_variable(name)].dims == ("sample",)
    # the logger's own samples in SI: g times 9.81, the rest as written
    np.testing.assert_allclose(rec["sample_axle_box_acceleration_3"].values,
                               columns["axle_box_acceleration_3"] * G, rtol=1e-12)
    np.testing.assert_array_equal(rec["sample_bogie_pitch_acceleration"].values, columns["bogie_pitch_acceleration"])
    np.testing.assert_array_equal(rec["sample_acceleration"].values, columns["acceleration"])
    # on the grid: the 11 Hz tone at the scan times, past the filter's ends (within 1 % of its amplitude)
    inner = slice(50, -50)
    expected = tone(rec["time"].values, 11.0)[inner]
    np.testing.assert_allclose(rec["axle_box_acceleration_3"].values[inner], expected, rtol=0, atol=0.01)


def test_the_units_of_a_channel_from_the_call_override_the_file(several, tmp_path):
    path, columns = several
    rec = read_recording(path, units={"axle_box_acceleration_3": "m s-2", "time": "s"})
    np.testing.assert_array_equal(rec["sample_axle_box_acceleration_3"].values, columns["axle_box_acceleration_3"])
    with pytest.raises(ValueError, match=r"units= names column\(s\) \['gps_latitude'\] the recording does not read"):
        read_recording(path, units={"gps_latitude": "deg"})
    with pytest.raises(ValueError, match="column 'acceleration' given two units"):
        read_recording(path, acceleration_units="g", units={"acceleration": "m s-2"})
    with pytest.raises(TypeError, match="units= must map column names to units"):
        read_recording(path, units={"axle_box_acceleration_3": 9.81})


@pytest.mark.parametrize("column, unit, allowed", [
    ("axle_box_acceleration_2", "mg", "the acceleration units allowed are 'm s-2', 'm/s^2', 'm/s2', 'm s^-2', 'g'"),
    ("body_pitch_acceleration", "g", "the angular acceleration units allowed are 'rad s-2', 'rad/s^2', 'rad/s2', "
                                     "'rad s^-2'"),
    # a gyro's rate in an acceleration's unit, or in degrees
    ("bogie_pitch_rate", "rad s-2", "the angular rate units allowed are 'rad/s', 'rad s-1', 'rad s^-1'"),
    ("trailing_bogie_pitch_rate", "deg/s", "the angular rate units allowed are 'rad/s', 'rad s-1', 'rad s^-1'"),
])
def test_a_channel_in_an_unknown_unit_is_refused_naming_the_column_and_the_units(tmp_path, column, unit, allowed):
    t, a, v = logger(100)
    path = write_csv(tmp_path / "bad.csv", {"time": t, "acceleration": a, column: a, "speed": v},
                     f"time=s; acceleration=m s-2; speed=m/s; {column}={unit}")
    with pytest.raises(DataFileError) as info:
        read_recording(path)
    message = str(info.value)
    assert "\n" not in message
    assert f"column {column!r} (the channel {column}) has units {unit!r} (from the file)" in message
    assert allowed in message
    with pytest.raises(DataFileError, match=f"column {column!r} .* \\(from units=\\{{"):
        read_recording(path, units={column: "furlongs"})


def test_a_gyro_s_pitch_rate_is_read_in_rad_per_s(tmp_path):
    """A pitch-rate column is the channel ``bogie_pitch_rate`` (rad/s), resampled as the bounce is."""
    t, a, v = logger(200)
    rate = 0.02 * tone(t, 2.0)
    path = write_csv(tmp_path / "gyro.csv", {"time": t, "acceleration": a, "bogie_pitch_rate": rate, "speed": v},
                     "time=s; acceleration=m s-2; speed=m/s; bogie_pitch_rate=rad s-1")
    rec = read_recording(path)
    assert rec.attrs["recording_channels"] == "bogie_acceleration bogie_pitch_rate"
    assert "bogie_pitch_rate=rad s-1" in rec.attrs["recording_units"]
    assert rec["bogie_pitch_rate"].attrs["units"] == "rad/s"
    np.testing.assert_array_equal(rec["sample_bogie_pitch_rate"].values, rate)
    # the grid coincides with the samples here: the rate's scans are its samples, as the bounce's are
    np.testing.assert_array_equal(rec["bogie_acceleration"].values, a[:rec.sizes["scan"]])
    np.testing.assert_array_equal(rec["bogie_pitch_rate"].values, rate[:rec.sizes["scan"]])


def test_a_channel_without_units_or_beside_a_second_bounce_is_refused(tmp_path):
    t, a, v = logger(100)
    path = write_csv(tmp_path / "nounit.csv", {"time": t, "acceleration": a, "axle_box_acceleration_4": a,
                                               "speed": v}, "time=s; acceleration=m s-2; speed=m/s")
    with pytest.raises(DataFileError, match=r"no units for column 'axle_box_acceleration_4' \(the channel "
                                            r"axle_box_acceleration_4\): give units=\{'axle_box_acceleration_4'"):
        read_recording(path)
    assert read_recording(path, units={"axle_box_acceleration_4": "g"})["sample_axle_box_acceleration_4"].values[
        5] == pytest.approx(a[5] * G, rel=1e-12)
    both = write_csv(tmp_path / "both.csv", {"time": t, "acceleration": a, "bogie_acceleration": a, "speed": v},
                     "time=s; acceleration=m s-2; speed=m/s; bogie_acceleration=m s-2")
    with pytest.raises(DataFileError, match="has both the column 'acceleration' and 'bogie_acceleration'"):
        read_recording(both)
    # naming it the acceleration column reads it as the bounce
    rec = read_recording(both, acceleration="bogie_acceleration")
    assert rec.attrs["recording_channels"] == "bogie_acceleration"
    assert rec.attrs["recording_ignored_columns"] == "acceleration"
    beyond = a.copy()
    beyond[40] = 60 * G
    path = write_csv(tmp_path / "beyond.csv", {"time": t, "acceleration": a, "axle_box_acceleration_1": beyond,
                                               "speed": v}, "time=s; acceleration=m s-2; speed=m/s; "
                                                            "axle_box_acceleration_1=m s-2")
    with pytest.raises(DataFileError, match=r"data row 41: 'axle_box_acceleration_1' 588.6 m s-2 is beyond "
                                            r"max_acceleration"):
        read_recording(path)


def test_netcdf_and_parquet_channels_take_their_units_from_the_file(tmp_path):
    t, a, v = logger(200)
    ds = xr.Dataset({"time": ("n", t, {"units": "s"}), "acceleration": ("n", a, {"units": "m s-2"}),
                     "axle_box_acceleration_2": ("n", a / G, {"units": "g"}), "speed": ("n", v, {"units": "m/s"})})
    ds.to_netcdf(tmp_path / "r.nc", engine="netcdf4")
    fields = [pa.field(n, pa.float64(), metadata={"units": u}) for n, u in
              (("time", "s"), ("acceleration", "m s-2"), ("trailing_bogie_pitch_acceleration", "rad s-2"),
               ("speed", "m/s"))]
    table = pa.table([pa.array(c) for c in (t, a, 0.1 * a, v)], schema=pa.schema(fields))
    pq.write_table(table, tmp_path / "r.parquet")
    nc = read_recording(tmp_path / "r.nc")
    np.testing.assert_allclose(nc["axle_box_acceleration_2"].values, nc["bogie_acceleration"].values, rtol=1e-12)
    parquet = read_recording(tmp_path / "r.parquet")
    np.testing.assert_allclose(parquet["sample_trailing_bogie_pitch_acceleration"].values, 0.1 * a, rtol=1e-15)


def test_split_at_gaps_cuts_every_channel_with_its_pieces(tmp_path):
    t, a, v = logger(400)
    v = v.copy()
    v[180:200] = 0.0  # a stop
    b = tone(t, 5.0)
    path = write_csv(tmp_path / "stop.csv", {"time": t, "acceleration": a, "axle_box_acceleration_1": b, "speed": v},
                     "time=s; acceleration=m s-2; speed=m/s; axle_box_acceleration_1=m s-2")
    pieces = read_recording(path, split_at_gaps=True)
    assert len(pieces) == 2
    for piece in pieces:
        first, last = (int(r) - 1 for r in piece.attrs["source_rows"].split("-"))
        np.testing.assert_array_equal(piece["sample_axle_box_acceleration_1"].values, b[first:last + 1])
        assert piece["axle_box_acceleration_1"].sizes == piece["bogie_acceleration"].sizes


@pytest.fixture(scope="module")
def simulation():
    return railmc.add_noise(railmc.simulate(railmc.fra_profile(15.0, track_class=4, seed=1)), 0.03, seed=2)


@pytest.mark.parametrize("suffix", [".csv", ".nc", ".parquet"])
def test_several_channels_written_are_read_back(simulation, tmp_path, suffix):
    """Every channel written, at the simulation's grid: read back to the round-off of the units' conversion."""
    path = write_recording(simulation, tmp_path / f"all{suffix}", channels="all",
                           units={"axle_box_acceleration_4": "g"})
    rec = read_recording(path)
    assert rec.attrs["recording_channels"].split() == list(CHANNELS)
    for name in CHANNELS:
        a = simulation[name].values
        np.testing.assert_allclose(rec[name].values, a, rtol=0, atol=1e-12 * np.abs(a).max())
        assert rec[name].attrs["units"] == CHANNELS[name][1]
    chosen = write_recording(simulation, tmp_path / f"two{suffix}",
                             channels=["bogie_acceleration", "axle_box_acceleration_2"])
    assert read_recording(chosen).attrs["recording_channels"] == "bogie_acceleration axle_box_acceleration_2"
    alone = read_recording(write_recording(simulation, tmp_path / f"one{suffix}"))
    assert alone.attrs["recording_channels"] == "bogie_acceleration"  # by default the bounce alone, as before


def test_write_recording_refuses_bad_channels(simulation, tmp_path):
    with pytest.raises(ValueError, match=r"unknown channel\(s\) \['nope'\] in channels="):
        write_recording(simulation, tmp_path / "a.csv", channels=["nope"])
    with pytest.raises(ValueError, match="channels must be 'all' or a list"):
        write_recording(simulation, tmp_path / "a.csv", channels="axle_box_acceleration_1")
    with pytest.raises(ValueError, match="bogie_acceleration is written as the column 'acceleration' alone"):
        write_recording(simulation, tmp_path / "a.csv", channel="trailing_bogie_acceleration",
                        channels=["bogie_acceleration"])
    with pytest.raises(ValueError, match="units of bogie_pitch_acceleration 'g' unknown; allowed: 'rad s-2'"):
        write_recording(simulation, tmp_path / "a.csv", channels="all", units={"bogie_pitch_acceleration": "g"})
    with pytest.raises(ValueError, match="units of bogie_pitch_rate 'rad s-2' unknown; allowed: 'rad/s'"):
        write_recording(simulation, tmp_path / "a.csv", channels="all", units={"bogie_pitch_rate": "rad s-2"})
    with pytest.raises(ValueError, match=r"units= names channel\(s\) \['axle_box_acceleration_1'\] not written"):
        write_recording(simulation, tmp_path / "a.csv", units={"axle_box_acceleration_1": "g"})
    with pytest.raises(ValueError, match=r"the simulation lacks the channel\(s\) \['axle_box_acceleration_1'\]"):
        write_recording(simulation.drop_vars("axle_box_acceleration_1"), tmp_path / "a.csv",
                        channels=["axle_box_acceleration_1"])
    assert not list(tmp_path.iterdir())  # nothing half-written
