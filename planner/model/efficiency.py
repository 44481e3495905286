"""The objective (docs/model.md §6)."""

from __future__ import annotations


def covert_secure_energy_efficiency(rate_avg, energy):
    """C&SEE φ = R̄ / E_sum, in bit/s per J (the paper's ``P1a``)."""
    return rate_avg / energy


def bits_per_joule(rate_avg, T, energy):
    """Delivered covert and secure bits per joule, R̄ T / E_sum, in bit/J."""
    return rate_avg * T / energy
