"""The exact one-cycle joint maps in closed form (Moebius maps of tan(phi/2)): orbits, multipliers, the batch engine."""
