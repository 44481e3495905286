"""Simulation jobs (the kernels): what is drawn per trial and what each slot
accumulates.

A job runs ``trials`` independent trials in every slot of one phase. Its work is cut in
seeding blocks (:mod:`linksim.montecarlo.streams`); :meth:`run_block` simulates one block in
chunks of ``chunk`` trials and returns a :class:`Tally`. Kernels reuse chunk-sized buffers so
memory does not grow with the trial count.

Draw semantics (what each trial is):
- warden, ``worst`` placement: the warden stands at the searched worst position of each slot;
  per trial the jamming power P_J ~ U[0, P̂] and the model's extra variate (fading X, the
  radiometer's Gamma statistic, or the noise level), one decision under H0 and one under H1.
- warden, ``disk`` placement: the warden's true position is uniform in its error disk, one
  position per trial shared by all slots (the warden does not move during the flight).
- the relay, in every job with disk placements (warden ``disk``, ``rate2``) and r_R > 0:
  its true position uniform in the disk of radius r_R around the slot's waypoint, drawn per
  trial and independently per slot (its own two variates of the slot's stream, so r_R = 0 draws
  nothing and leaves every other number as it was); one draw serves every link of that slot and
  trial. ``worst`` placements, ``outage-is`` and ``rate1`` put the relay at the searched worst
  position instead.
- ``outage-is``: the instantaneous warden's per-block covert outage at the worst position by
  importance sampling of the fading X.
- ``rate1``: per slot and trial |h_RR|² ~ Exp(ψ) and P_J; the relay's rate both at the worst
  jamming draw P_J = P̂ and at P_J ~ U[0, P̂], with the relay at its disk point farthest from S.
- ``rate2``: the eavesdropper's true position uniform in its disk, one per trial shared by all
  phase-2 slots.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from linksim.montecarlo.disks import uniform_disk_into
from linksim.montecarlo.physics import (
    Radio, link_capacity, link_capacity_into, phase1_rate_into, relay_ground_gain, relay_ground_gain_into,
    source_warden_mean_gain,
)
from linksim.montecarlo.streams import SHARED, Tally, job_key, generator
from linksim.montecarlo.wardens import WardenModel, block_detection_error

# variate indices of the per-variate generators
_V_PJ, _V_EXTRA, _V_RADIUS, _V_ANGLE, _V_SI = 0, 1, 2, 3, 4
_V_RELAY_RADIUS, _V_RELAY_ANGLE = 5, 6  # per-slot streams: the relay's true position (r_R > 0)
_LN10_OVER_10 = np.log(10.0) / 10.0


class _RelayDraws:
    """The relay's true positions in one seeding block of a job: uniform in the disk of radius r_R
    around each slot's waypoint, one per trial and slot, from the slot's own two variates.

    ``active`` is False for r_R = 0: then no generator exists and :meth:`draw` returns the
    waypoint itself, so the job consumes no extra random numbers."""

    def __init__(self, radio: Radio, centers: np.ndarray, seed: int, key: int, block: int, chunk: int):
        self.radius, self.centers = radio.r_R, centers
        self.active = radio.r_R > 0
        if self.active:
            slots = range(len(centers))
            self.g_rad = [generator(seed, key, block, 1 + s, _V_RELAY_RADIUS) for s in slots]
            self.g_ang = [generator(seed, key, block, 1 + s, _V_RELAY_ANGLE) for s in slots]
            self.u_radius, self.xy = np.empty(chunk), np.empty((2, chunk))
            self.u_angle, self.work = np.empty(chunk, dtype=np.float32), np.empty(chunk, dtype=np.float32)

    def draw(self, s: int, m: int) -> np.ndarray:
        """The relay in slot ``s`` for the next ``m`` trials: (m, 2), or the waypoint (2,), m.

        The radius variate is a float64 uniform, the angle variate a float32 one (the direction
        is single precision anyway, see :func:`uniform_disk_into`)."""
        if not self.active:
            return self.centers[s]
        u_radius, u_angle = self.u_radius[:m], self.u_angle[:m]
        self.g_rad[s].random(out=u_radius)
        self.g_ang[s].random(out=u_angle, dtype=np.float32)
        return uniform_disk_into(self.centers[s], self.radius, u_radius, u_angle, self.xy[:, :m], self.work[:m])

    def witness(self, ground_xy: np.ndarray, relay_xy: np.ndarray) -> "_Witness | np.ndarray":
        """What a drawn minimum records: the ground node's (x, y), and the relay's when it moves."""
        return _Witness(ground_xy, relay_xy) if self.active else ground_xy


class _Witness:
    """Row i of several (m, k) arrays side by side, built only for the row a minimum asks for."""

    def __init__(self, *parts: np.ndarray):
        self.parts = parts

    def __getitem__(self, i: int) -> np.ndarray:
        return np.concatenate([p[i] for p in self.parts])


class _Slots:
    """A kernel's tally rows: one per slot (the slots of its array field named ``per_slot``),
    then ``extra_rows`` more (the rate kernels' per-trial phase average)."""

    per_slot = "P_S"
    extra_rows = 0

    @property
    def slots(self) -> int:
        return len(getattr(self, self.per_slot))

    @property
    def rows(self) -> int:
        return self.slots + self.extra_rows


@dataclass(frozen=True, eq=False)
class WardenJob(_Slots):
    """Radiometer decisions of one warden model in every phase-1 slot."""

    model: WardenModel
    placement: str  # "worst" or "disk"
    trials: int
    relay: np.ndarray  # (S, 2) m: the searched worst relay positions ("worst"), the waypoints ("disk")
    P_S: np.ndarray  # (S,) W
    radio: Radio
    position: np.ndarray | None = None  # (S, 2) warden position per slot ("worst")
    threshold: np.ndarray | None = None  # (S,) detection threshold, W ("worst")

    @property
    def name(self) -> str:
        return f"warden/{self.model.label}/{self.placement}"

    def run_block(self, seed: int, block: int, start: int, count: int, chunk: int) -> Tally:
        if self.placement == "worst":
            return self._worst(seed, block, start, count, chunk)
        return self._disk(seed, block, start, count, chunk)

    # -- fixed position per slot -------------------------------------------------------------
    def _worst(self, seed, block, start, count, chunk) -> Tally:
        r, key, name = self.radio, job_key(self.name), self.model.name
        tally = Tally(self.slots)
        t0 = np.empty(chunk)
        extra = np.empty(chunk)
        for s in range(self.slots):
            a = float(relay_ground_gain(r, self.relay[s], self.position[s]))
            b = float(self.P_S[s] * source_warden_mean_gain(r, self.position[s]))
            tau = float(self.threshold[s])
            jam_range = r.P_J_max * a
            g_pj = generator(seed, key, block, 1 + s, _V_PJ)
            g_x = generator(seed, key, block, 1 + s, _V_EXTRA) if name != "paper" else None
            fa = md = outage = 0
            for c0 in range(0, count, chunk):
                m = min(chunk, count - c0)
                T, X = t0[:m], extra[:m]
                g_pj.random(out=T)
                if name == "finite":
                    g_x.standard_gamma(float(self.model.samples), out=X)
                    X *= 1.0 / self.model.samples  # radiometer statistic / power ~ Gamma(n, 1/n)
                    T *= jam_range
                    T += r.sigma2  # H0 power P_J a + σ²
                    fa += np.count_nonzero(T * X > tau)
                    T += b  # H1 power
                    T *= X
                    md += np.count_nonzero(T < tau)
                    continue
                T *= jam_range  # P_J a
                if name == "noise-uncertainty":
                    g_x.random(out=X)  # U[0,1) -> U[-ρ, ρ] dB
                    X *= 2.0 * self.model.rho_dB * _LN10_OVER_10
                    X -= self.model.rho_dB * _LN10_OVER_10
                    np.exp(X, out=X)
                    X *= r.sigma2  # the warden's unknown noise power
                    T += X
                else:
                    T += r.sigma2
                fa += np.count_nonzero(T > tau)
                if name == "instantaneous":
                    g_x.standard_exponential(out=X)  # |ζ|²
                    X *= b  # received source power in this block
                    T += X
                    md += np.count_nonzero(T < tau)
                    dep = block_detection_error(X, a, r.P_J_max)
                    tally.add("block_dep", s, dep)
                    outage += np.count_nonzero(dep < 1.0 - r.eps)
                else:
                    T += b
                    md += np.count_nonzero(T < tau)
            tally.count("false_alarms", s, fa)
            tally.count("misses", s, md)
            if name == "instantaneous":
                tally.count("outages", s, outage)
        return tally.compact()

    # -- warden position uniform in its disk -------------------------------------------------
    def _disk(self, seed, block, start, count, chunk) -> Tally:
        r, key, name = self.radio, job_key(self.name), self.model.name
        if name not in ("paper", "instantaneous"):
            raise ValueError(f"the disk placement is simulated for paper and instantaneous, not {name}")
        tally = Tally(self.slots)
        g_rad = generator(seed, key, block, SHARED, _V_RADIUS)
        g_ang = generator(seed, key, block, SHARED, _V_ANGLE)
        g_pj = [generator(seed, key, block, 1 + s, _V_PJ) for s in range(self.slots)]
        g_x = [generator(seed, key, block, 1 + s, _V_EXTRA) for s in range(self.slots)] if name == "instantaneous" else None
        relay = _RelayDraws(r, self.relay, seed, key, block, chunk)
        warden_buf, u1, u2 = np.empty((2, chunk)), np.empty(chunk), np.empty(chunk)
        T_buf, X_buf, a_buf, jam_buf, tau_buf, b_buf = (np.empty(chunk) for _ in range(6))
        mask_buf = np.empty(chunk, dtype=bool)
        fa, md, outage = (np.zeros(self.slots, dtype=np.int64) for _ in range(3))
        center = np.asarray(r.q_W)
        for c0 in range(0, count, chunk):
            m = min(chunk, count - c0)
            warden = warden_buf[:, :m]  # rows x, y: each coordinate contiguous
            g_rad.random(out=u1[:m])
            g_ang.random(out=u2[:m])
            xy = uniform_disk_into(center, r.r_W, u1[:m], u2[:m], warden)  # (m, 2)
            mean_gain_SW = source_warden_mean_gain(r, xy)
            T, a, jam_range, tau, b, mask = T_buf[:m], a_buf[:m], jam_buf[:m], tau_buf[:m], b_buf[:m], mask_buf[:m]
            for s in range(self.slots):
                q_relay = relay.draw(s, m)
                relay_ground_gain_into(r, q_relay, warden[0], warden[1], a, T)
                np.multiply(r.P_J_max, a, out=jam_range)  # P̂ a
                np.add(r.sigma2, jam_range, out=tau)  # the threshold τ* = σ² + P̂ a (wardens.infinite_sample_threshold)
                np.multiply(self.P_S[s], mean_gain_SW, out=b)
                g_pj[s].random(out=T)
                T *= jam_range
                T += r.sigma2
                fa[s] += np.count_nonzero(np.greater(T, tau, out=mask))
                if name == "instantaneous":
                    X = X_buf[:m]
                    g_x[s].standard_exponential(out=X)
                    X *= b
                    T += X
                    dep = block_detection_error(X, a, r.P_J_max)
                    tally.add("block_dep", s, dep)
                    outage[s] += np.count_nonzero(dep < 1.0 - r.eps)
                else:
                    T += b
                md[s] += np.count_nonzero(np.less(T, tau, out=mask))
                # the worst drawn position: largest signal-to-jamming ratio λ = b / (P̂ a)
                neg_lambda = np.negative(np.divide(b, jam_range, out=b), out=b)
                tally.minimum("neg_lambda", s, neg_lambda, start + c0, relay.witness(xy, q_relay))
        for s in range(self.slots):
            tally.count("false_alarms", s, fa[s])
            tally.count("misses", s, md[s])
            if name == "instantaneous":
                tally.count("outages", s, outage[s])
        return tally.compact()


def outage_log_scale(lam, eps):
    """c = ε/λ per slot, the exponent of the outage probability e^{-c} (inf where λ = 0: no
    outage is possible)."""
    return np.where(lam > 0, eps / np.where(lam > 0, lam, 1.0), np.inf)


@dataclass(frozen=True, eq=False)
class OutageImportanceJob(_Slots):
    """Per-block covert outage of the instantaneous warden at the worst position, by importance
    sampling: X ~ Exp(θ) with θ = min(1, λ/ε) instead of Exp(1), weight e^{-(1-θ)X}/θ.

    The weights are stored multiplied by e^{c}, c = ε/λ, so they stay O(1) even for outage
    probabilities far below the float range; the estimate is e^{-c} times their mean.
    """

    trials: int
    relay: np.ndarray
    P_S: np.ndarray
    radio: Radio
    position: np.ndarray
    log_scale: np.ndarray  # (S,) c = ε/λ at the position (:func:`outage_log_scale`)

    name = "outage-is/instantaneous/worst"

    def run_block(self, seed, block, start, count, chunk) -> Tally:
        r, key = self.radio, job_key(self.name)
        tally = Tally(self.slots)
        X = np.empty(chunk)
        for s in range(self.slots):
            c = float(self.log_scale[s])
            if not np.isfinite(c):
                continue
            a = float(relay_ground_gain(r, self.relay[s], self.position[s]))
            b = float(self.P_S[s] * source_warden_mean_gain(r, self.position[s]))
            theta = min(1.0, 1.0 / c)
            g = generator(seed, key, block, 1 + s, _V_EXTRA)
            for c0 in range(0, count, chunk):
                m = min(chunk, count - c0)
                x = X[:m]
                g.standard_exponential(out=x)
                x *= 1.0 / theta  # X ~ Exp(rate θ)
                outage = block_detection_error(b * x, a, r.P_J_max) < 1.0 - r.eps
                w = np.where(outage, np.exp(c - (1.0 - theta) * x) / theta, 0.0)
                tally.add("weight", s, w)
                tally.add("weight_sq", s, w * w)
                tally.count("events", s, np.count_nonzero(outage))
        return tally.compact()


class _SlotsWithAverage(_Slots):
    """A rate kernel: one tally row per slot and one extra row for the per-trial phase average."""

    extra_rows = 1

    def _block_start(self):
        """The radio, this kernel's stream key, the slot count and an empty tally."""
        return self.radio, job_key(self.name), self.slots, Tally(self.rows)


@dataclass(frozen=True, eq=False)
class RelayRateJob(_SlotsWithAverage):
    """The relay's phase-1 rate over |h_RR|² ~ Exp(ψ) and the jamming power, per slot.

    Accumulates, per slot, sums of (R - ref) and (R - ref)² at the worst jamming draw
    P_J = P̂ (``worst``) and at P_J ~ U[0, P̂] (``joint``), and per trial the slot average
    (α/N1)Σ R of the semantics the plan claims (``average``, one extra row).
    """

    trials: int
    P_S: np.ndarray  # (S,)
    gain_SR: np.ndarray  # (S,) |h_SR(n)|² at the relay positions
    reference: np.ndarray  # (S,) centering constants (the claims), bit/s
    average_weight: float  # α / N1
    claimed: str  # "worst" (jam_in_rate = peak) or "joint" (mean)
    radio: Radio

    name = "rate1"

    def run_block(self, seed, block, start, count, chunk) -> Tally:
        r, key, S, tally = self._block_start()
        g_si = [generator(seed, key, block, 1 + s, _V_SI) for s in range(S)]
        g_pj = [generator(seed, key, block, 1 + s, _V_PJ) for s in range(S)]
        signal = self.P_S * self.gain_SR  # P_S|h_SR|² per slot, W
        weight = self.average_weight
        average_reference = float(weight * np.sum(self.reference))
        si, pj, worst_buf, avg, work = (np.empty(chunk) for _ in range(5))
        for c0 in range(0, count, chunk):
            m = min(chunk, count - c0)
            h, u, worst, y, tmp = si[:m], pj[:m], worst_buf[:m], avg[:m], work[:m]
            y[:] = 0.0
            for s in range(S):
                g_si[s].standard_exponential(out=h)
                h *= r.psi  # |h_RR|², CN(0, ψ)
                g_pj[s].random(out=u)
                u *= r.P_J_max  # P_J
                phase1_rate_into(signal[s], r.P_J_max, h, r.sigma2, r.B, worst)
                joint = phase1_rate_into(signal[s], u, h, r.sigma2, r.B, u)  # P_J is not needed again
                y += np.multiply(worst if self.claimed == "worst" else joint, weight, out=tmp)
                for label, rate in (("worst", worst), ("joint", joint)):  # the sums rates.py reads
                    d = np.subtract(rate, self.reference[s], out=rate)
                    tally.add(f"{label}_sum", s, d)
                    tally.add(f"{label}_sq", s, np.multiply(d, d, out=tmp))
            d = np.subtract(y, average_reference, out=y)
            tally.add("average_sum", S, d)
            tally.add("average_sq", S, np.multiply(d, d, out=tmp))
        return tally.compact()


@dataclass(frozen=True, eq=False)
class SecrecyRateJob(_SlotsWithAverage):
    """Phase-2 secrecy rate at eavesdropper positions uniform in its disk (one per trial) and,
    with r_R > 0, relay positions uniform in its disk (per trial and slot; R->D and R->E both
    from that position).

    Per slot: violations of the claim (rate below claim - tol), the smallest margin and its
    position(s); per trial: the phase-2 average ((1-α)/N2)Σ[R2]^+ (last row; its witness is the
    eavesdropper's position, the relay's part NaN: every slot has its own).
    """

    trials: int
    relay: np.ndarray  # (S, 2) waypoints, m
    P_R: np.ndarray  # (S,)
    capacity_D: np.ndarray  # (S,) B log2(1 + P_R |h_RD|²/σ²) at the waypoints, bit/s
    claim: np.ndarray  # (S,) claimed R2_sec, bit/s
    tolerance: np.ndarray  # (S,) bit/s
    average_weight: float  # (1 - α)/N2
    average_claim: float  # claimed R̄, bit/s
    average_tolerance: float
    radio: Radio

    name = "rate2"
    per_slot = "P_R"

    def run_block(self, seed, block, start, count, chunk) -> Tally:
        r, key, S, tally = self._block_start()
        g_rad = generator(seed, key, block, SHARED, _V_RADIUS)
        g_ang = generator(seed, key, block, SHARED, _V_ANGLE)
        e_buf, u1, u2, acc = np.empty((2, chunk)), np.empty(chunk), np.empty(chunk), np.empty(chunk)
        rate_buf, work_buf, mask_buf = np.empty(chunk), np.empty(chunk), np.empty(chunk, dtype=bool)
        center, q_D = np.asarray(r.q_E), np.asarray(r.q_D)
        relay = _RelayDraws(r, self.relay, seed, key, block, chunk)
        no_relay = np.full((chunk, 2), np.nan)
        for c0 in range(0, count, chunk):
            m = min(chunk, count - c0)
            e, y, rate, work, mask = e_buf[:, :m], acc[:m], rate_buf[:m], work_buf[:m], mask_buf[:m]
            g_rad.random(out=u1[:m])
            g_ang.random(out=u2[:m])
            xy = uniform_disk_into(center, r.r_E, u1[:m], u2[:m], e)  # (m, 2), each coordinate contiguous
            y[:] = 0.0
            for s in range(S):
                q_relay = relay.draw(s, m)
                capacity_D = (link_capacity(self.P_R[s], relay_ground_gain(r, q_relay, q_D), r.sigma2, r.B)
                              if relay.active else self.capacity_D[s])
                gain_RE = relay_ground_gain_into(r, q_relay, e[0], e[1], rate, work)
                rate = np.subtract(capacity_D, link_capacity_into(self.P_R[s], gain_RE, r.sigma2, r.B, rate), out=rate)
                y += np.maximum(rate, 0.0, out=work)
                margin = np.subtract(rate, self.claim[s], out=rate)
                tally.count("violations", s, np.count_nonzero(np.less(margin, -self.tolerance[s], out=mask)))
                tally.minimum("margin", s, margin, start + c0, relay.witness(xy, q_relay))
            y *= self.average_weight
            margin = y - self.average_claim
            tally.count("violations", S, np.count_nonzero(margin < -self.average_tolerance))
            tally.minimum("margin", S, margin, start + c0, relay.witness(xy, no_relay[:m]))
        return tally.compact()
