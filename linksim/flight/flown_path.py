"""The flown path at the plan's slot instants, and what the planner's model says of it.

**Slot instants.** The planner evaluates slot n (1..N) with the relay at q[n], the end of
segment n, reached at t_n = Σ_{k<=n} δk. The flown position of slot n is the estimated track
(:mod:`linksim.flight.estimation`, plan coordinates, vehicle time in s) at t0 + t_n, t0 the
schedule start on the vehicle's clock; its altitude is the flown altitude there (not the
plan's H).

At the flown positions the relay's position is measured, so the planner's bounds take no relay
error disk there (:func:`flown_gains`); the planned values they are compared with are the
plan's own, with its r_R.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from linksim.flight.flight_settings import FlightTolerances
from planner import model
from planner.design import Evaluation, SlotBounds, slot_bounds, slot_gains


def along_track_lag(positions_xy, waypoints, directions, speeds, min_speed: float = 0.5,
                    dead_band_m: float = 0.0) -> np.ndarray:
    """How late (s, positive) the relay is at each slot instant: the along-track error
    -(p_n - q[n]) · u_n divided by the planned speed v_n; NaN where v_n < ``min_speed`` m/s
    (a near-hover segment has no meaningful along-track time).

    ``dead_band_m``: along-track errors up to this many metres count as on time, and larger ones
    by their excess only. A plan designed for a relay position error r_R keeps every guarantee
    anywhere within r_R of q[n] at the slot instant, so an offset inside that disk is not
    lateness (the tracking check bounds it); beyond it, the lag is the time to reach the disk.
    """
    along = np.einsum("ij,ij->i", np.asarray(positions_xy) - np.asarray(waypoints), directions)
    if dead_band_m > 0:
        along = np.sign(along) * np.maximum(np.abs(along) - dead_band_m, 0.0)
    speeds = np.asarray(speeds, dtype=float)
    with np.errstate(divide="ignore", invalid="ignore"):
        return np.where(speeds >= min_speed, -along / speeds, np.nan)


@dataclass(frozen=True)
class HorizontalTolerance:
    """How far (m) the flown relay may be from q[n] horizontally, and why."""

    limit_m: float
    relay_error_radius: bool  # True: the plan's r_R; False: the tolerance position_m

    @property
    def source(self) -> str:
        """``"r_R"`` or ``"position_m"``: which setting the limit is."""
        return "r_R" if self.relay_error_radius else "position_m"

    def describe(self) -> str:
        return (f"the plan's relay error radius r_R = {self.limit_m:g} m" if self.relay_error_radius
                else f"tolerance {self.limit_m:g} m")


def horizontal_tolerance(scenario, tolerances: FlightTolerances) -> HorizontalTolerance:
    """The plan's r_R when its scenario has r_R > 0, else ``position_m`` (module docstring)."""
    r_R = float(scenario.r_R)
    if r_R > 0:
        return HorizontalTolerance(r_R, True)
    return HorizontalTolerance(tolerances.position_m, False)


def flown_gains(scenario, flown_xy, altitudes):
    """The planner's robust gains at flown slot positions ``flown_xy`` (N+1, 2) m and altitudes
    (N,) m, with the warden's and eavesdropper's disks but none around the relay: its flown
    position is measured (``relay_error`` 0, not the plan's r_R)."""
    return slot_gains(scenario, flown_xy, altitudes, relay_error=0.0)


def energy_between(times, energy_J, t_start: float, t_end: float) -> float | None:
    """Energy drawn between two times from a cumulative counter (linear interpolation), J;
    None if the samples do not cover [t_start, t_end]."""
    times = np.asarray(times, dtype=float)
    energy = np.asarray(energy_J, dtype=float)
    if len(times) < 2 or times[0] > t_start or times[-1] < t_end:
        return None
    return float(np.interp(t_end, times, energy) - np.interp(t_start, times, energy))


@dataclass(frozen=True)
class FlownSlots:
    """The flown slot positions and what the planner's model says of them."""

    times: np.ndarray  # (N,) vehicle time of slot instants t0 + t_n, s
    positions: np.ndarray  # (N, 3) flown position at the slot instants, m
    start: np.ndarray  # (3,) flown position at t0, m
    end: np.ndarray  # (3,) flown position at t0 + T, m


def flown_slots(track, profile, t0: float) -> FlownSlots:
    """Sample the track at the slot instants t0 + t_n, n = 1..N."""
    times = t0 + profile.arrival_times[1:]
    pos, _ = track.at(times)
    start, _ = track.at(t0)
    end, _ = track.at(t0 + profile.T)
    return FlownSlots(times=times, positions=pos, start=start, end=end)


@dataclass(frozen=True)
class FlownPath:
    """What the checks compare: the flown slot positions against the plan, and the planner's
    per-slot bounds at the flown positions and altitudes (``flown``) and at the plan's (``planned``)."""

    plan: object  # planner.plan.Plan
    profile: object  # linksim.flight.mission_builder.FlightProfile
    tolerances: FlightTolerances
    t0: float
    slots: FlownSlots
    horizontal_error: np.ndarray  # (N,) m
    altitude_error: np.ndarray  # (N,) m
    timing_error: np.ndarray  # (N,) s, NaN near hover
    flown_speed: np.ndarray  # (N,) m/s
    planned: Evaluation
    flown: SlotBounds
    horizontal: HorizontalTolerance


def measure_flown_path(plan, profile, track, t0: float, tolerances: FlightTolerances) -> FlownPath:
    """Sample the track at the slot instants and evaluate the planner's model along it."""
    sc, design = plan.scenario, plan.design
    slots = flown_slots(track, profile, t0)
    q = profile.waypoints
    flown_xy = np.vstack([slots.start[:2], slots.positions[:, :2]])
    return FlownPath(
        plan=plan, profile=profile, tolerances=tolerances, t0=t0, slots=slots,
        horizontal_error=np.linalg.norm(slots.positions[:, :2] - q[1:], axis=1),
        altitude_error=np.abs(slots.positions[:, 2] - profile.altitude),
        timing_error=along_track_lag(slots.positions[:, :2], q[1:], profile.segment_directions(),
                                     profile.speeds, dead_band_m=float(sc.r_R)),
        flown_speed=model.segment_speeds(flown_xy, design.alpha, sc.T, sc.N1, sc.N2),
        planned=plan.evaluation(),
        flown=slot_bounds(sc, design, flown_gains(sc, flown_xy, slots.positions[:, 2])),
        horizontal=horizontal_tolerance(sc, tolerances),
    )
