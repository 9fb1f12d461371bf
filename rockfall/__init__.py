"""3-D lumped-mass rockfall tracer with impact fragmentation (see rockfall/README.md)."""
from .trajectories import read_trajectories

__all__ = ["read_trajectories"]
