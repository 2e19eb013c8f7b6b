"""Recordings: an accelerometer's file from a train in service, made railmc's input.

A recording holds time stamps at the logger's rate, a vertical acceleration channel and
the train's motion from an odometer or GNSS, the speed or the position, over any length.
:func:`read_recording` checks it, converts it to SI and resamples it onto a uniform grid
in position, as railmc's simulations are laid out; :func:`write_recording` writes one
from a simulation.

Formats (by suffix, or ``format=``): CSV ``.csv``, NetCDF ``.nc``, Parquet ``.parquet``.
The default CSV layout::

    # any comment lines (ignored)
    # units: time=s; acceleration=m s-2; speed=m/s
    time,acceleration,speed
    0.000,0.0132,41.67
    0.002,-0.0871,41.67
    ...

optional ``#`` comment lines, one of which may state the columns' units (``# units:`` then
``column=unit`` pairs separated by semicolons, before the header); one header row naming
the columns; then one numeric row per sample. The columns are ``time`` (s),
``acceleration`` (m s-2, the leading bogie's bounce) and either ``speed`` (m/s) or
``position`` (m); other names are given to :func:`read_recording`. A column named as a
channel of :data:`railmc.model.vehicle.CHANNELS` (``axle_box_acceleration_1`` .. ``_4``,
``bogie_pitch_acceleration``, a gyro's ``bogie_pitch_rate``, ...) is that channel, read and
resampled as the bounce is, in its units (``m s-2`` or ``g``; ``rad s-2`` for a pitch
acceleration; ``rad/s``, ``rad s-1`` or ``rad s^-1`` for a pitch rate); other columns are
ignored (the recording's ``recording_ignored_columns`` names them). NetCDF files hold the
columns as 1-D variables of one dimension with a ``units`` attribute each; Parquet files
as columns whose field metadata ``units`` names the unit (or a file-level metadata key
``units`` holding ``column=unit; ...``).

The logger: a ``# logger:`` comment line before a CSV's header (``field=value`` pairs of
:class:`railmc.LoggerParams` separated by semicolons, e.g. ``# logger: order=2;
cutoff_hz=110; phase=causal; sample_rate=500``), a NetCDF global attribute ``logger`` or a
Parquet file-level metadata key ``logger`` of the same text says what filter the channels
passed through (``logger=`` of :func:`read_recording` replaces it); the inference's model
then passes its channels through the same filter. A file that states none is read, and
inferred, as the sensors gave it. :func:`log_channels` makes a simulation's channels a
logger's (filter, then quantisation), and :func:`write_recording` states its logger.

Units (a call's ``*_units`` override the file's): time ``s``, ``ms``; acceleration ``m s-2``
(also ``m/s^2``, ``m/s2``, ``m s^-2``) or ``g`` (9.81 m s-2, :data:`railmc.params.GRAVITY`);
speed ``m/s`` (``m s-1``), ``km/h``; position ``m``, ``km`` (:data:`UNITS`). A time column
of datetimes (Parquet timestamps) is read as the time from its first sample, in s; so is
one whose units, stated in the file, read ``"<unit> since <date>"`` (NetCDF's CF
convention, :data:`TIME_SINCE_UNITS`); neither takes given time units.

The position ``x`` of the result is the file's position column as it is, or the speed
integrated from 0 at the first row (a held speed, an odometer's value held between its
updates, first made smooth over ``speed_smoothing`` s: :mod:`.smoothing`, which says what
it assumes; the result's ``speed_smoothing*`` and ``speed_steps`` attributes say what it
did); ``start_chainage`` puts the first row at that chainage instead. With
``split_at_gaps`` the pieces keep the record's positions: the speed is integrated through
the stops (the logger gives the speed there), but a gap in
time leaves the distance across it unknown, and the integral starts from 0 (or the start
chainage) again after one (the piece's ``position_origin`` says so). With a position
column the speed is its time derivative (``numpy.gradient``), and a stop is any row at
which it, or the speed over a step next to the row, is below ``min_speed``: an odometer
whose counts are coarse against the logger's step reads as stops; give its speed instead.
A record longer than :data:`MAX_LINE_LENGTH` (2000 km) is refused as a likely error of
units, and so is a grid larger than this machine's free memory, both before the grid is made.

The package by job: :mod:`.read` (the formats and units, :func:`read_recording`),
:mod:`.checks` (the row checks: time going back, ranges, gaps and stops), :mod:`.resample`
(a piece onto the uniform position grid, by :func:`railmc.quality.resample_in_time`, passed
on here), :mod:`.smoothing` (a held speed made smooth), :mod:`.write` (:func:`write_recording`),
:mod:`.logger` (:func:`log_channels`) and :mod:`.sensor` (:func:`sense_channels`,
:func:`odometer_speed`: what a real sensor and odometer do, for a study's truth).
"""
from ..quality.filters import ANTI_ALIAS_FRACTION, ANTI_ALIAS_ORDER, UNIFORM_STEPS, resample_in_time
from .checks import GAP_FACTOR, MAX_ACCELERATION, MAX_LINE_LENGTH, MAX_SPEED, MIN_PIECE_LENGTH, MIN_ROWS, MIN_SPEED
from .logger import log_channels
from .read import (
           BOUNCE_CHANNEL,
           COLUMN_ROLES,
           RECORDING_FORMATS,
           SUFFIX_FORMATS,
           TIME_SINCE_UNITS,
           UNITS,
           read_recording,
)
from .resample import COINCIDENT
from .sensor import odometer_positions, odometer_speed, pink_noise, sense_channels
from .smoothing import SPEED_SMOOTHING, TRAIN_ACCELERATION
from .write import write_recording

__all__ = ["BOUNCE_CHANNEL", "COLUMN_ROLES",
           "RECORDING_FORMATS", "SUFFIX_FORMATS", "UNITS", "TIME_SINCE_UNITS", "MIN_ROWS", "MIN_PIECE_LENGTH",
           "MAX_SPEED", "MAX_ACCELERATION", "GAP_FACTOR", "MIN_SPEED", "MAX_LINE_LENGTH", "ANTI_ALIAS_FRACTION",
           "ANTI_ALIAS_ORDER", "COINCIDENT", "UNIFORM_STEPS", "SPEED_SMOOTHING", "TRAIN_ACCELERATION", "read_recording",
           "write_recording", "resample_in_time", "log_channels", "sense_channels", "odometer_speed",
           "odometer_positions", "pink_noise"]
