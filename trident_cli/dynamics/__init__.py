"""Simulations: the named result, the route dispatch, the closed-form route and the general integrator."""
