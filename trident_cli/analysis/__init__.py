"""Limit-cycle analysis: first-order equilibria (eq. (19)-(25)), exact periodic orbits, Floquet multipliers."""
