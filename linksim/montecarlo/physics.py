"""The physical link the Monte-Carlo verifier simulates (docs/model.md §2–§4, before any bound).

Channel gains at *true* positions come from :mod:`planner.model.channels` (the physical
channel, one home); nothing here calls the planner's robust or bound functions. Powers in W,
gains linear, rates in bit/s, positions in m.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from planner import model
from planner.plan import Plan


@dataclass(frozen=True)
class Radio:
    """The scenario constants a simulation kernel needs (small and picklable)."""

    sigma2: float
    P_J_max: float
    beta0: float
    eta: float
    H: float
    eps: float
    B: float
    psi: float
    q_S: tuple[float, float]
    q_D: tuple[float, float]
    q_W: tuple[float, float]  # estimated warden position q̂_W
    r_W: float
    q_E: tuple[float, float]  # estimated eavesdropper position q̂_E
    r_E: float
    r_R: float = 0.0  # the relay's true position is within r_R of its waypoint in every slot

    @classmethod
    def of(cls, plan: Plan) -> "Radio":
        sc = plan.scenario
        return cls(sigma2=sc.sigma2, P_J_max=sc.P_J_max, beta0=sc.beta0, eta=sc.eta, H=sc.H,
                   eps=sc.eps, B=sc.B, psi=sc.psi, q_S=tuple(sc.q_S), q_D=tuple(sc.q_D),
                   q_W=tuple(sc.q_W), r_W=sc.r_W, q_E=tuple(sc.q_E), r_E=sc.r_E, r_R=sc.r_R)


def relay_positions(plan: Plan) -> tuple[np.ndarray, np.ndarray]:
    """Planned relay positions q[n] of the phase-1 slots (N1, 2) and of the phase-2 slots (N2, 2),
    m: the centres of the relay's error disks (radius ``Radio.r_R``)."""
    q = np.asarray(plan.waypoints, dtype=float)
    n1 = plan.scenario.N1
    return q[1:n1 + 1], q[n1 + 1:]


def relay_ground_gain(radio: Radio, q_relay, ground_xy):
    """|h_XR|² between the relay at ``q_relay`` and ground node(s) at their true position(s)
    ``ground_xy`` (..., 2): the LoS air-to-ground law of ``phase1abR`` / ``phase2abR``."""
    return model.air_to_ground_gain(ground_xy, q_relay, radio.H, radio.beta0)


def relay_ground_gain_into(radio: Radio, q_relay, ground_x, ground_y, out, work):
    """:func:`relay_ground_gain` for ground nodes given by their coordinate rows ``ground_x``,
    ``ground_y`` (m,), written into ``out`` (m,) with ``work`` (m,) as scratch: the same
    operations in the same order as :func:`planner.model.air_to_ground_gain`, so the same
    numbers bit for bit, without its six temporaries (the kernels' inner loops). ``q_relay`` is
    one position (2,) or one per node (m, 2). Returns ``out``."""
    q_relay = np.asarray(q_relay)
    dx = np.subtract(q_relay[..., 0], ground_x, out=out)
    np.multiply(dx, dx, out=out)
    dy = np.subtract(q_relay[..., 1], ground_y, out=work)
    out += np.multiply(dy, dy, out=work)
    out += radio.H**2
    return np.divide(radio.beta0, out, out=out)


def source_warden_mean_gain(radio: Radio, warden_xy):
    """Mean S->W gain |h̄_SW|² = E|h_SW|² at the warden's true position(s) (``phase1StoW``)."""
    return model.ground_to_ground_mean_gain(np.asarray(radio.q_S), warden_xy, radio.beta0, radio.eta)


def phase1_instantaneous_rate(P_S, gain_SR, P_J, self_interference, sigma2, B):
    """B log2(1 + P_S|h_SR|² / (P_J |h_RR|² + σ²)), bit/s: the relay's rate for one draw of the
    jamming power and of the residual self-interference gain |h_RR|² (``phase1rate`` before
    Jensen's step)."""
    return B * np.log2(1.0 + P_S * gain_SR / (P_J * self_interference + sigma2))


def phase1_rate_into(signal, P_J, self_interference, sigma2, B, out):
    """:func:`phase1_instantaneous_rate` with the received power P_S|h_SR|² given as ``signal``
    (W), written into ``out`` (m,), which may be ``P_J`` itself: the same operations in the same
    order, so the same numbers bit for bit, without the five temporaries of the expression (the
    relay-rate kernel's inner loop). Returns ``out``, bit/s."""
    np.multiply(P_J, self_interference, out=out)
    out += sigma2
    np.divide(signal, out, out=out)
    out += 1.0
    np.log2(out, out=out)
    out *= B
    return out


def link_capacity(P, gain, sigma2, B):
    """B log2(1 + P|h|²/σ²), bit/s, of one phase-2 link (``phase2rate``)."""
    return model.secrecy_capacity_term(P, gain, sigma2, B)


def link_capacity_into(P, gain, sigma2, B, out):
    """:func:`link_capacity` of one scalar power ``P`` written into ``out`` (m,), which may be
    ``gain`` itself: the same operations in the same order as
    :func:`planner.model.secrecy_capacity_term`, so the same numbers bit for bit. Returns ``out``, bit/s."""
    np.multiply(P, gain, out=out)
    out /= sigma2
    out += 1.0
    np.log2(out, out=out)
    out *= B
    return out


def secrecy_rate(radio: Radio, P_R, q_relay, eavesdropper_xy):
    """R_D - R_E at the eavesdropper's true position(s), bit/s (``phase2rate``; no robust bound)."""
    g_RD = relay_ground_gain(radio, q_relay, np.asarray(radio.q_D))
    g_RE = relay_ground_gain(radio, q_relay, eavesdropper_xy)
    return link_capacity(P_R, g_RD, radio.sigma2, radio.B) - link_capacity(P_R, g_RE, radio.sigma2, radio.B)
