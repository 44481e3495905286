"""What the requirement checks share in their per-slot rows: positions, the bound's relay
clause, and the slot a check reports as its worst."""

from __future__ import annotations

import numpy as np

from foundation.verdicts import FAIL, INCONCLUSIVE, combine

#: What a bound adds when the relay has a position error (r_R > 0).
RELAY_DISK_CLAUSE = " and every relay position within r_R of its waypoint"


def xy(p) -> list[float]:
    """A position (x, y), m, as the document stores it."""
    return [float(p[0]), float(p[1])]


def drawn_relay(witness):
    """The relay's (x, y) in a drawn minimum's witness (ground node, then relay), or None when
    the relay was not drawn (r_R = 0: it stood at its waypoint)."""
    return xy(witness[2:4]) if len(witness) >= 4 and np.all(np.isfinite(witness[2:4])) else None


def summarize(verdicts, estimate, lower, upper, bound):
    """(check verdict, index of the worst slot, its margin estimate - bound).

    The worst slot: among failing slots the one whose upper bound lies farthest below the bound;
    else among inconclusive ones the smallest estimated margin; else the smallest lower margin."""
    verdicts = np.asarray(verdicts, dtype=object)
    estimate, lower, upper = (np.asarray(v, dtype=float) for v in (estimate, lower, upper))
    bound = np.broadcast_to(np.asarray(bound, dtype=float), estimate.shape)
    if np.any(verdicts == FAIL):
        idx = np.flatnonzero(verdicts == FAIL)
        worst = idx[np.argmin((upper - bound)[idx])]
    elif np.any(verdicts == INCONCLUSIVE):
        idx = np.flatnonzero(verdicts == INCONCLUSIVE)
        worst = idx[np.argmin((estimate - bound)[idx])]
    else:
        worst = int(np.argmin(lower - bound))
    return combine(verdicts), int(worst), float(estimate[worst] - bound[worst])
