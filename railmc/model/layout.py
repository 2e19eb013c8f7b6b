"""Where a run's track, profiled section and scans lie."""
from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field

import numpy as np

from ..kernels.vti import window_origin
from ..numerics import FRACTION_TOLERANCE, POSITION_TOLERANCE, whole_intervals, whole_steps
from ..params import SimulationParams, SpeedProfile, TrackParams, VehicleParams

__all__ = ["RunLayout", "MIN_WINDOW_MARGIN", "lead_positions"]

#: Least track (m) a window keeps on either side of the car.
MIN_WINDOW_MARGIN = 5.0


def lead_positions(profile: SpeedProfile, first_x: float, dt: float, last_x: float) -> np.ndarray:
    """Positions (m, profile frame) of the leading wheel at every scan of a run at a varying speed.

    The run starts at ``first_x`` at time 0 and ends at the last scan before the leading
    wheel passes ``last_x``. The positions are the exact integral of the speed: over time,
    trapezoids on the scans and the knots (the speed is linear between them); over
    position, ``x = x_i + v_i expm1(k_i (t - t_i)) / k_i`` on each piece of slope ``k_i``.
    """
    span = last_x - first_x
    if not span > 0:
        return np.array([first_x])
    n_max = int(math.floor(span / (profile.minimum * dt))) + 2
    steps = np.arange(n_max + 1) * dt
    if profile.over == "time":
        t = np.union1d(steps, [a for a in profile.at if 0.0 < a < steps[-1]])
        v = profile.speed_at(t)
        x = first_x + np.concatenate([[0.0], np.cumsum(0.5 * (v[1:] + v[:-1]) * np.diff(t))])
        positions = x[np.searchsorted(t, steps)]
    else:
        # pieces of linear speed: before the first knot, between knots, after the last
        at = np.asarray(profile.at, dtype=float)
        v_at = np.asarray(profile.speed, dtype=float)
        edges = np.concatenate([[min(first_x, at[0]) - 1.0], at, [max(last_x, at[-1]) + 1.0]])
        v_edges = np.concatenate([[v_at[0]], v_at, [v_at[-1]]])
        slope = np.diff(v_edges) / np.diff(edges)
        with np.errstate(divide="ignore", invalid="ignore"):
            duration = np.where(slope != 0, np.log(v_edges[1:] / v_edges[:-1]) / slope, np.diff(edges) / v_edges[:-1])
        k0 = int(np.searchsorted(edges, first_x, side="right")) - 1
        # time at each edge, 0 at first_x
        v_start = v_edges[k0] + slope[k0] * (first_x - edges[k0])
        t_edges = np.full(edges.size, np.nan)
        t_edges[k0 + 1] = (np.log(v_edges[k0 + 1] / v_start) / slope[k0] if slope[k0] != 0
                           else (edges[k0 + 1] - first_x) / v_start)
        for i in range(k0 + 1, edges.size - 1):
            t_edges[i + 1] = t_edges[i] + duration[i]
        starts_x = edges.copy()
        starts_t = t_edges.copy()
        starts_x[k0], starts_t[k0] = first_x, 0.0
        v_starts = v_edges.copy()
        v_starts[k0] = v_start
        piece = np.clip(np.searchsorted(starts_t[k0:-1], steps, side="right") - 1 + k0, k0, edges.size - 2)
        dtp = steps - starts_t[piece]
        kp = slope[piece]
        with np.errstate(divide="ignore", invalid="ignore"):
            positions = np.where(kp != 0, starts_x[piece] + v_starts[piece] * np.expm1(kp * dtp) / kp,
                                 starts_x[piece] + v_starts[piece] * dtp)
    return positions[positions <= last_x + POSITION_TOLERANCE]


@dataclass(frozen=True)
class RunLayout:
    """Where the track, the profiled section and the scans lie.

    Positions ``x`` are in the profile frame (0 at the start of the profiled section); the
    track runs from ``-lead_in`` to ``profile_length + lead_out``. Scan ``t`` puts the leading
    wheel at ``first_x + t * dx``; ``first_x`` is a whole number of scans before 0, so a scan
    falls exactly on the start of the profile.

    The model meshes ``n_elements`` elements: the whole track (``n_full_elements``) or a
    window of it that moves with the car by whole elements, keeping ``window_ahead`` m of
    track in front of the leading wheel (see :func:`railmc.kernels.window_origin`).

    At a varying speed (``lead_x`` given: the leading wheel's position at every scan, the
    scans ``dt`` apart in time) the profile is held on its own grid, ``first_x + i dx`` for
    grid point ``i`` (``dx`` the distance per scan at the lowest speed), or at the positions
    ``grid`` gives (a recording's: the leading wheel's at every scan); each wheel reads it
    linearly between grid points, and between two scans the wheels move linearly. At a
    constant speed the grid points are the scans.
    """

    profile_length: float
    lead_in: float
    lead_out: float
    dx: float
    first_x: float
    n_scans: int
    n_elements: int
    element_length: float
    wheel_offsets: tuple[float, float, float, float]
    n_full_elements: int
    window_ahead: float
    lead_x: np.ndarray | None = field(default=None, compare=False, repr=False)
    grid: np.ndarray | None = field(default=None, compare=False, repr=False)

    @classmethod
    def build(cls, profile_length: float, vehicle: VehicleParams, track: TrackParams,
              sim: SimulationParams, duration: float | None = None) -> RunLayout:
        if not (profile_length >= 0 and math.isfinite(profile_length)):
            raise ValueError(f"profile length must be finite and >= 0 m, got {profile_length!r}")
        dx = sim.scan_spacing
        need = vehicle.length + sim.end_clearance
        if sim.lead_in <= need:
            raise ValueError(
                f"SimulationParams.lead_in = {sim.lead_in} m is too short: the vehicle "
                f"({vehicle.length:.2f} m) and the end clearance ({sim.end_clearance} m) need "
                f"more than {need:.2f} m"
            )
        if sim.lead_out <= sim.end_clearance:
            raise ValueError(
                f"SimulationParams.lead_out = {sim.lead_out} m must exceed the end clearance "
                f"({sim.end_clearance} m)"
            )
        lead_x = None
        if dx > 0:
            n_before = math.floor((sim.lead_in - need) / dx)
            first_x = -n_before * dx
            last_x = profile_length + sim.lead_out - sim.end_clearance
            if isinstance(sim.speed, SpeedProfile):  # sim.varies
                lead_x = lead_positions(sim.speed, first_x, sim.dt, last_x)
                n_scans = lead_x.size
            else:
                n_scans = whole_steps(last_x - first_x, dx) + 1
        else:
            first_x = -(sim.lead_in - need)
            n_scans = 0
        if duration is not None:
            if not (duration > 0 and math.isfinite(duration)):
                raise ValueError(f"duration must be > 0 s, got {duration!r}")
            n_dur = int(round(duration / sim.dt)) + 1
            if dx > 0 and n_dur > n_scans:
                raise ValueError(
                    f"duration {duration} s runs the vehicle off the track: at most "
                    f"{(n_scans - 1) * sim.dt:.3f} s fit"
                )
            n_scans = n_dur
            if lead_x is not None:
                lead_x = lead_x[:n_scans]
        if n_scans < 2:
            raise ValueError("the run has fewer than two scans: give a duration at zero speed")
        track_length = sim.lead_in + profile_length + sim.lead_out
        n_full = whole_intervals(track_length, track.Ls)
        n_window, ahead = n_full, float(n_full * track.Ls)
        window = sim.window_length
        if window is not None and window < n_full * track.Ls:
            n_window = whole_intervals(window, track.Ls)
            margin = (n_window * track.Ls - vehicle.length) / 2
            if margin < MIN_WINDOW_MARGIN:
                raise ValueError(
                    f"SimulationParams.track_window = {sim.track_window} m is too short: the vehicle "
                    f"({vehicle.length:.2f} m) needs at least {MIN_WINDOW_MARGIN} m of track on either side")
            ahead = margin
        return cls(float(profile_length), sim.lead_in, sim.lead_out, dx, first_x, int(n_scans),
                   int(n_window), track.Ls, vehicle.wheel_offsets, int(n_full), ahead, lead_x)

    def with_grid(self, first_x: float, n_scans: int) -> RunLayout:
        """The same track with another scan grid (e.g. a measurement's), checked to fit (constant speed)."""
        if self.varies:
            raise ValueError("a run at a varying speed has no uniform scan grid: give its motion with with_motion")
        lay = dataclasses.replace(self, first_x=float(first_x), n_scans=int(n_scans))
        lay._check_fits()
        return lay

    def with_motion(self, lead_x, grid=None) -> RunLayout:
        """The same track with another motion: the leading wheel's position at every scan (m, profile frame).

        ``grid``: the profile grid's positions (m, increasing; default uniform, ``dx`` apart from ``lead_x[0]``).
        """
        lead_x = np.asarray(lead_x, dtype=float)
        if lead_x.ndim != 1 or lead_x.size < 2 or not np.all(np.diff(lead_x) >= 0):
            raise ValueError("lead_x must be a non-decreasing 1-D array of at least two positions (m)")
        if grid is not None:
            grid = np.asarray(grid, dtype=float)
            if grid.ndim != 1 or grid.size < 2 or not np.all(np.diff(grid) > 0):
                raise ValueError("grid must be an increasing 1-D array of at least two positions (m)")
        lay = dataclasses.replace(self, first_x=float(lead_x[0]), n_scans=int(lead_x.size), lead_x=lead_x, grid=grid)
        lay._check_fits()
        return lay

    def _check_fits(self) -> None:
        track_length = self.n_full_elements * self.element_length
        rear = self.x0_track - self.wheel_offsets[-1]
        front = self.lead_track(self.n_scans - 1)
        if rear < 0 or front > track_length:
            raise ValueError(
                f"the scan grid puts wheels off the track ({rear:.2f} m to {front:.2f} m on a "
                f"{track_length:.2f} m track)"
            )

    @property
    def varies(self) -> bool:
        """Whether the speed varies (the wheels' motion is given scan by scan)."""
        return self.lead_x is not None

    def _motion(self) -> np.ndarray:
        """``lead_x``, which a layout that :attr:`varies` has."""
        assert self.lead_x is not None, "a layout at a constant speed has no motion"
        return self.lead_x

    @property
    def scan_x(self) -> np.ndarray:
        """Leading wheel position (m, profile frame) at every scan."""
        if self.varies:
            return np.array(self.lead_x)
        return self.first_x + self.dx * np.arange(self.n_scans)

    @property
    def n_grid(self) -> int:
        """Points of the profile grid that the run reads (the scans, at a constant speed)."""
        if not self.varies:
            return self.n_scans
        if self.grid is not None:
            return int(self.grid.size) + 1
        return int(whole_steps(self._motion()[-1] - self.first_x, self.dx)) + 2

    @property
    def grid_x(self) -> np.ndarray:
        """Profile-frame position (m) of every grid point."""
        if self.grid is not None:
            return np.append(self.grid, 2 * self.grid[-1] - self.grid[-2])
        return self.first_x + self.dx * np.arange(self.n_grid)

    def _grid_index(self, x) -> np.ndarray:
        """Fractional grid point of profile-frame positions, linear beyond the grid's ends."""
        x = np.asarray(x, dtype=float)
        if self.grid is None:
            return (x - self.first_x) / self.dx
        g = self.grid
        index = np.interp(x, g, np.arange(g.size, dtype=float))
        before, after = x < g[0], x > g[-1]
        index = np.where(before, (x - g[0]) / (g[1] - g[0]), index)
        return np.where(after, g.size - 1 + (x - g[-1]) / (g[-1] - g[-2]), index)

    def wheel_grid_table(self, substeps: int = 1) -> np.ndarray:
        """Each wheel's fractional grid point at every sub-step edge, (n_edges, 4), for the kernel.

        Empty (0, 4) at a constant speed, where the kernel needs none.
        """
        if not self.varies:
            return np.zeros((0, 4))
        lead = np.asarray(self.lead_x, dtype=float)
        n = lead.size
        if substeps == 1:
            edges = lead
        else:
            t = np.arange(1, substeps) / substeps
            inner = lead[:-1, None] + t[None, :] * (lead[1:] - lead[:-1])[:, None]
            edges = np.append(np.column_stack([lead[:-1], inner]).ravel(), lead[-1])
        offsets = np.asarray(self.wheel_offsets, dtype=float)
        table = self._grid_index(edges[:, None] - offsets[None, :])
        assert table.shape == ((n - 1) * substeps + 1, 4)
        return np.ascontiguousarray(table)

    @property
    def kernel_motion(self) -> np.ndarray:
        """The leading wheel's track position (m) at every scan for the kernel (empty at a constant speed)."""
        if not self.varies:
            return np.zeros(0)
        return np.ascontiguousarray(self._motion() + self.lead_in, dtype=np.float64)

    def lead_track(self, scan: float) -> float:
        """Leading wheel position on the track (m from its start) at a (fractional) scan, as the kernel moves it."""
        if not self.varies:
            return self.x0_track + scan * self.dx
        s = int(math.floor(scan + FRACTION_TOLERANCE))
        t = scan - s
        motion = self._motion()
        lead = motion[s] + self.lead_in
        if t <= FRACTION_TOLERANCE:
            return float(lead)
        return float(lead + t * (motion[s + 1] + self.lead_in - lead))

    def grid_position(self, scan: float, offset: float = 0.0) -> float:
        """Fractional grid point under a point ``offset`` m behind the leading wheel at a (fractional) scan."""
        if not self.varies:
            return scan - offset / self.dx if self.dx > 0 else 0.0
        return float(self._grid_index(self.lead_track(scan) - self.lead_in - offset))

    @property
    def x0_track(self) -> float:
        """Leading wheel position on the track (m from its start) at scan 0."""
        return self.first_x + self.lead_in

    @property
    def profile_scans(self) -> np.ndarray:
        """Indices of the scans whose leading wheel stands on the profiled section."""
        x = self.scan_x
        return np.flatnonzero((x >= -POSITION_TOLERANCE) & (x <= self.profile_length + POSITION_TOLERANCE))

    def wheel_offset_scans(self) -> tuple[np.ndarray, np.ndarray]:
        """Offsets of the wheels behind the leading one in scans, split in whole and fraction (constant speed)."""
        if self.varies:
            raise ValueError("at a varying speed the wheels' offsets in scans change along the run")
        if self.dx == 0:
            # standing still: the trailing wheels stand on the flat lead-in
            return np.array([0, 10**9, 10**9, 10**9], dtype=np.int64), np.zeros(4)
        d = np.asarray(self.wheel_offsets) / self.dx
        whole = np.floor(d + FRACTION_TOLERANCE)
        return whole.astype(np.int64), np.clip(d - whole, 0.0, 1.0)

    @property
    def windowed(self) -> bool:
        """Whether the model meshes a moving window rather than the whole track."""
        return self.n_elements < self.n_full_elements

    def wheel_x_track(self, scan: float) -> np.ndarray:
        """Track positions (m from the full track's start) of the four wheels at a (fractional) scan."""
        return self.lead_track(scan) - np.asarray(self.wheel_offsets)

    def window_origin(self, scan: int) -> int:
        """First element of the track window at a scan (0 for the full track)."""
        return int(window_origin(self.lead_track(scan), self.window_ahead, self.element_length,
                                 self.n_elements, self.n_full_elements))
