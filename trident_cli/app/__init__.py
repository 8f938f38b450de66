"""The application layer: scenario files in, named runs out; output checks, environment checks, JSON."""
