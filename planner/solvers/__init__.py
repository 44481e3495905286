"""Solvers of the paper's robust AO (Algorithm 2) and its sub-problems. No I/O here."""
