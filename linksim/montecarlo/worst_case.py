"""The worst cases of a check: deterministic searches of the error disks for the positions
that are worst for each claim (docs/model.md §10).

The warden's disk is searched jointly with the relay's for the largest detection ratio λ (the
smallest DEP*), the eavesdropper's jointly with the relay's for the smallest secrecy rate per
slot and for the smallest phase-2 average.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from planner import model
from linksim.montecarlo.check_settings import CheckSettings
from linksim.montecarlo.disks import farthest_in_disk, maximize_over_disks, nearest_in_disk
from linksim.montecarlo.physics import Radio, relay_ground_gain, secrecy_rate, source_warden_mean_gain


@dataclass(frozen=True)
class WardenWorstCase:
    """Per phase-1 slot: the warden position in its disk and the relay position in its own disk
    jointly maximizing λ = P_S|h̄_SW|²/(P̂|h_RW|²) (minimizing DEP*), and the gains there."""

    position: np.ndarray  # (N1, 2) m, the warden
    relay: np.ndarray  # (N1, 2) m, the relay (the waypoint when r_R = 0)
    gain_RW: np.ndarray  # a
    mean_gain_SW: np.ndarray  # |h̄_SW|²
    lam: np.ndarray
    dep_star: np.ndarray  # the paper's DEP* at that position (analytic)
    evaluations: int


def _one_disk_per_row(center, rows: int) -> np.ndarray:
    """The centre of one error disk repeated for each of ``rows`` searches (rows, 2), m: the
    warden's or eavesdropper's disk searched for every slot at once."""
    return np.broadcast_to(np.asarray(center, dtype=float), (rows, 2))


def search_warden(radio: Radio, q1: np.ndarray, P_S: np.ndarray, settings: CheckSettings) -> WardenWorstCase:
    """Deterministic search of the warden's disk (interior grid, boundary, local refinement),
    jointly with the relay's: for each candidate warden point the relay stands where it jams
    that point least (its disk point farthest from it: the LoS gain falls with distance), so the
    maximum over the warden disk is the joint maximum over both."""

    def ratio(points):  # (N1, G, 2) -> |h̄_SW|² / |h_RW|², independent of P_S so P_S = 0 slots stay defined
        relay = farthest_in_disk(q1[:, None, :], radio.r_R, points)
        return source_warden_mean_gain(radio, points) / relay_ground_gain(radio, relay, points)

    opt = maximize_over_disks(ratio, _one_disk_per_row(radio.q_W, len(q1)), radio.r_W, settings.search_rings,
                              settings.search_angles, settings.search_boundary)
    relay = farthest_in_disk(q1, radio.r_R, opt.position)
    a = relay_ground_gain(radio, relay, opt.position)
    g = source_warden_mean_gain(radio, opt.position)
    return WardenWorstCase(position=opt.position, relay=relay, gain_RW=a, mean_gain_SW=g,
                           lam=model.detection_ratio(P_S, g, a, radio.P_J_max),
                           dep_star=model.detection_error_probability(P_S, g, a, radio.P_J_max),
                           evaluations=opt.evaluations)


def source_relay_worst(radio: Radio, q1: np.ndarray):
    """The relay position in each phase-1 slot's disk farthest from the source (weakest S->R link), m."""
    return farthest_in_disk(q1, radio.r_R, np.asarray(radio.q_S))


@dataclass(frozen=True)
class EavesdropperWorstCase:
    """Per phase-2 slot: the eavesdropper and relay positions with the smallest secrecy rate
    found, and for the whole flight the eavesdropper position minimizing the phase-2 average."""

    position: np.ndarray  # (N2, 2) m: the eavesdropper at the smallest secrecy rate found
    relay: np.ndarray  # (N2, 2) m: the relay there (the waypoint when r_R = 0)
    rate: np.ndarray  # (N2,) secrecy rate there, bit/s
    average_position: np.ndarray  # (2,) minimizer of the phase-2 average ((1-α)/N2)Σ[R2]^+
    average: float  # bit/s
    average_rates: np.ndarray  # (N2,) each slot's secrecy rate there, bit/s
    average_relay: np.ndarray  # (N2, 2) m: each slot's relay there
    evaluations: int


#: Relay candidates per slot on the arc of its disk between the point nearest the eavesdropper
#: and the point farthest from D (where the smallest secrecy rate for a given eavesdropper lies).
SECRECY_ARC_POINTS = 9


def secrecy_relay_candidates(radio: Radio, q2: np.ndarray, eavesdropper_xy) -> np.ndarray:
    """Relay positions (..., K, 2) to minimize the secrecy rate over, for an eavesdropper at
    ``eavesdropper_xy`` (q2 and it broadcast to (...)): the disk point nearest E, then K - 1
    points of the disk boundary on the shorter arc from the direction of E to the direction away
    from D (a relay both farther from D and nearer E has a smaller secrecy rate, so the minimum
    lies there; a heuristic search, every candidate a physical position). One candidate, the
    waypoint, when r_R = 0."""
    q2 = np.asarray(q2, dtype=float)
    nearest = nearest_in_disk(q2, radio.r_R, eavesdropper_xy)
    if radio.r_R <= 0:
        return nearest[..., None, :]
    to_e = np.asarray(eavesdropper_xy, dtype=float) - q2
    away_d = q2 - np.asarray(radio.q_D)
    a0 = np.arctan2(to_e[..., 1], to_e[..., 0])
    turn = np.angle(np.exp(1j * (np.arctan2(away_d[..., 1], away_d[..., 0]) - a0)))  # in (-π, π]
    phi = a0[..., None] + turn[..., None] * np.linspace(0.0, 1.0, SECRECY_ARC_POINTS - 1)
    arc = q2[..., None, :] + radio.r_R * np.stack([np.cos(phi), np.sin(phi)], axis=-1)
    return np.concatenate([np.broadcast_to(nearest[..., None, :], arc.shape[:-2] + (1, 2)), arc], axis=-2)


def worst_secrecy_rate(radio: Radio, P_R, q2: np.ndarray, eavesdropper_xy):
    """(rates (...), relay positions (..., 2)): the smallest secrecy rate over the relay
    candidates of :func:`secrecy_relay_candidates` for an eavesdropper at ``eavesdropper_xy``."""
    relay = secrecy_relay_candidates(radio, q2, eavesdropper_xy)
    e = np.asarray(eavesdropper_xy, dtype=float)[..., None, :]
    rates = secrecy_rate(radio, np.asarray(P_R, dtype=float)[..., None], relay, e)
    k = np.argmin(rates, axis=-1)
    return (np.take_along_axis(rates, k[..., None], axis=-1)[..., 0],
            np.take_along_axis(relay, k[..., None, None], axis=-2)[..., 0, :])


def search_eavesdropper(radio: Radio, q2: np.ndarray, P_R: np.ndarray, alpha: float,
                        settings: CheckSettings) -> EavesdropperWorstCase:
    """Deterministic search of the eavesdropper's disk jointly with the relay's, per slot
    (:func:`per_slot_eavesdropper`) and for the phase-2 average (:func:`average_eavesdropper`:
    one eavesdropper position for the whole flight, E does not move; the relay's error is its
    own in every slot)."""
    grid = (settings.search_rings, settings.search_angles, settings.search_boundary)
    position, relay, rate, n_slot = per_slot_eavesdropper(radio, q2, P_R, grid)
    e_avg, average, avg_rates, avg_relay, n_avg = average_eavesdropper(radio, q2, P_R, alpha, grid)
    return EavesdropperWorstCase(
        position=position, relay=relay, rate=rate, average_position=e_avg, average=average,
        average_rates=avg_rates, average_relay=avg_relay, evaluations=n_slot + n_avg)


def per_slot_eavesdropper(radio: Radio, q2: np.ndarray, P_R: np.ndarray, grid: tuple[int, int, int]):
    """(eavesdropper (N2, 2) m, relay (N2, 2) m, secrecy rate (N2,) bit/s, evaluations): the
    smallest secrecy rate found per phase-2 slot.

    The eavesdropper disk searched for the largest R->E gain with the relay at its disk point
    nearest each candidate; with r_R > 0 also the relay's disk (as an offset from the waypoint)
    for the smallest secrecy rate, with E at its disk point nearest each candidate relay
    position (all slots at once, :func:`maximize_over_disks`); the smaller secrecy rate of the
    two is the worst case. ``grid``: rings, angles and boundary points of the search."""

    def gain(points):  # (N2, G, 2) -> the R->E gain, the relay at its disk point nearest each point
        return relay_ground_gain(radio, nearest_in_disk(q2[:, None, :], radio.r_R, points), points)

    per_slot = maximize_over_disks(gain, _one_disk_per_row(radio.q_E, len(q2)), radio.r_E, *grid)
    position = per_slot.position
    relay = nearest_in_disk(q2, radio.r_R, position)
    rate = secrecy_rate(radio, P_R, relay, position)
    if radio.r_R <= 0:
        return position, relay, rate, per_slot.evaluations

    def neg_secrecy(relay_xy):  # E at its point nearest each relay position
        return -secrecy_rate(radio, P_R[:, None], relay_xy, nearest_in_disk(radio.q_E, radio.r_E, relay_xy))

    joint = maximize_over_disks(neg_secrecy, q2, radio.r_R, *grid)
    r_j = joint.position
    e_j = nearest_in_disk(radio.q_E, radio.r_E, r_j)
    rate_j = secrecy_rate(radio, P_R, r_j, e_j)
    better = rate_j < rate
    return (np.where(better[:, None], e_j, position), np.where(better[:, None], r_j, relay),
            np.where(better, rate_j, rate), per_slot.evaluations + joint.evaluations)


def average_eavesdropper(radio: Radio, q2: np.ndarray, P_R: np.ndarray, alpha: float,
                         grid: tuple[int, int, int]):
    """(eavesdropper (2,) m, phase-2 average bit/s, each slot's secrecy rate (N2,) bit/s and
    relay (N2, 2) m there, evaluations): the eavesdropper position minimizing the phase-2
    average ((1-α)/N2)Σ[R2]^+, each slot's relay at its worst (:func:`worst_secrecy_rate`); with
    r_R > 0, at the position found, each slot's relay disk then searched in full."""

    def neg_average(points):  # (1, G, 2) -> the phase-2 term of R̄ for E at each point, each slot's relay at its worst
        rates, _ = worst_secrecy_rate(radio, P_R[:, None], q2[:, None, :], points)
        return -model.phase2_average_rate(alpha, rates.T)[None, :]

    avg = maximize_over_disks(neg_average, _one_disk_per_row(radio.q_E, 1), radio.r_E, *grid)
    e_avg, average = avg.position[0], float(-avg.value[0])
    avg_rates, avg_relay = worst_secrecy_rate(radio, P_R, q2, np.broadcast_to(e_avg, q2.shape))
    if radio.r_R <= 0:
        return e_avg, average, avg_rates, avg_relay, avg.evaluations

    def neg_secrecy_at(relay_xy):
        return -secrecy_rate(radio, P_R[:, None], relay_xy, e_avg)

    refined = maximize_over_disks(neg_secrecy_at, q2, radio.r_R, *grid)
    better = -refined.value < avg_rates
    avg_rates = np.where(better, -refined.value, avg_rates)
    avg_relay = np.where(better[:, None], refined.position, avg_relay)
    average = min(average, float(model.phase2_average_rate(alpha, avg_rates)))
    return e_avg, average, avg_rates, avg_relay, avg.evaluations + refined.evaluations


#: How the worst cases place the relay in its disk (the document's worst_case/relay).
RELAY_SEARCH = ("jointly with each other disk: against the warden at its disk point farthest from each "
                "candidate warden position (exact: the jamming gain falls with distance); for the R->E gain at "
                "its point nearest each candidate eavesdropper position (exact); for the per-slot secrecy rate "
                "also the relay disk searched as an offset from the waypoint with E at its point nearest the "
                "relay; for the phase-2 average the smallest secrecy rate over the relay's point nearest E and "
                f"{SECRECY_ARC_POINTS - 1} points of its boundary arc from the direction of E to the direction "
                "away from D, then at the eavesdropper position found each slot's relay disk searched in full; for R1 at its point farthest from S; the waypoint itself when r_R = 0")

