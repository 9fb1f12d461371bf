"""Rockfall tracer: lumped-mass 3-D trajectories on a DTM with impact fragmentation (SPEC §7)."""
