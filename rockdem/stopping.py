"""When an impact run stops (§4.3.5: the fragments right after the impact): rules over the run's samples.

Two rules. `OutputRule` (the default) stops once what the database stores can no longer change materially:
the ground has let go of the block and the fragment count and the largest fragments' masses and
velocities have stayed within tolerances over a window. `StopRule` (the strict rule, for checks) waits
until breakage has died out: no new crack over a window. There is no gravity in the scene, so a fragment
without contacts keeps its velocity; what keeps the strict rule running are late cracks inside ringing
fragments (BENCHMARKS.md measures what they change).

Kept apart from the scene so that a benchmark can replay the samples of one long run under other rules
(the dynamics do not depend on the rule until it stops the run).
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Optional

import numpy as np


@dataclass
class Sample:
    """What the rules see at one sample."""
    time: float
    cracks: int
    kinetic: float
    touched: bool               # the block has touched the ground
    first_contact: float
    last_contact: float
    n_contacts: int
    total_force: float          # Σ F_n of the ground now
    peak_force: float           # its maximum so far
    n_fragments: int = 0        # the stored outputs now (OutputRule)
    mass: Optional[np.ndarray] = None       # (10,) kg, largest first
    velocity: Optional[np.ndarray] = None   # (10, 3) m/s

    def ground_released(self) -> bool:
        """The block has touched the ground and the ground has stopped pushing (below 1e-3 of its peak)."""
        return self.touched and (self.n_contacts == 0 or self.total_force < 1e-3 * self.peak_force)


class StopRule:
    """The strict rule: stop once the ground has released the block and breakage has died out.

    The window is the contact time so far, at least `quiet` and at most 4·quiet. Breakage has died out when
    the window added at most crack_tolerance of the cracks; the ground has stopped pushing when its force is
    below 1e-3 of its peak.
    """

    def __init__(self, quiet: float, time_cap: float, e0: float, crack_tolerance: float = 0.0) -> None:
        self.quiet, self.time_cap, self.e0 = quiet, time_cap, e0
        self.crack_tolerance = crack_tolerance
        self.log: list[Sample] = []

    def update(self, s: Sample) -> Optional[str]:
        """Add a sample; the stop reason, or None to go on."""
        self.log.append(s)
        t = s.time
        window = min(max(self.quiet, t - s.first_contact if s.touched else 0.0), 4 * self.quiet)
        before = [x for x in self.log if x.time <= t - window]
        settled = bool(before) and s.cracks - before[-1].cracks <= self.crack_tolerance * s.cracks
        if s.touched and settled and (s.n_contacts == 0 and t - s.last_contact > window
                                      or s.total_force < 1e-3 * s.peak_force):
            return (f"separated: ground force below 1e-3 of its peak and at most {self.crack_tolerance:g} of "
                    f"the cracks in the last {window:.3g} s")
        if s.n_contacts and s.kinetic < 1e-4 * self.e0 and settled:
            return "at_rest: kinetic energy below 1e-4 of the initial one"
        if t >= self.time_cap:
            return f"time_cap: {self.time_cap} s reached"
        return None


class OutputRule:
    """Stop once the ground has released the block and the stored outputs have stayed put over `window`.

    The ground must have been released throughout the window. Stable means, between now and the last sample
    at least `window` earlier: the fragment count changed by
    at most count_tol of itself; each of the n_compared largest fragments' masses by at most mass_tol of the
    block's mass, and its velocity by at most velocity_tol of the impact speed.
    """

    def __init__(self, window: float, time_cap: float, block_mass: float, speed: float, *,
                 count_tol: float = 0.02, mass_tol: float = 0.01, velocity_tol: float = 0.02,
                 n_compared: int = 3, e0: float = 0.0) -> None:
        self.window, self.time_cap = window, time_cap
        self.block_mass, self.speed, self.e0 = block_mass, speed, e0
        self.count_tol, self.mass_tol, self.velocity_tol = count_tol, mass_tol, velocity_tol
        self.n_compared = n_compared
        self.log: list[Sample] = []
        self.released_since: Optional[float] = None   # start of the present stretch without ground push

    def change(self, a: Sample, b: Sample) -> tuple[float, float, float]:
        """(count, mass, velocity) changes from a to b, each as a fraction of its tolerance's reference."""
        k = self.n_compared
        dn = abs(b.n_fragments - a.n_fragments) / max(b.n_fragments, 1)
        dm = float(np.max(np.abs(b.mass[:k] - a.mass[:k]))) / self.block_mass
        dv = float(np.max(np.linalg.norm(b.velocity[:k] - a.velocity[:k], axis=1))) / self.speed
        return dn, dm, dv

    def update(self, s: Sample) -> Optional[str]:
        """Add a sample; the stop reason, or None to go on."""
        self.log.append(s)
        t = s.time
        if not s.ground_released():
            self.released_since = None
        elif self.released_since is None:
            self.released_since = t
        elif t - self.released_since >= self.window:
            # the window lies wholly after the ground let go: compare with its first sample
            before = [x for x in self.log if self.released_since <= x.time <= t - self.window]
            if before:
                dn, dm, dv = self.change(before[-1], s)
                if dn <= self.count_tol and dm <= self.mass_tol and dv <= self.velocity_tol:
                    return (f"outputs_stable: ground released; over the last {self.window:.3g} s the count "
                            f"changed by {dn:.3g} (tolerance {self.count_tol:g}), the {self.n_compared} "
                            f"largest masses by {dm:.3g} of the block's (tolerance {self.mass_tol:g}) and their "
                            f"velocities by {dv:.3g} of the impact speed (tolerance {self.velocity_tol:g})")
        if s.n_contacts and s.kinetic < 1e-4 * self.e0:
            return "at_rest: kinetic energy below 1e-4 of the initial one"
        if t >= self.time_cap:
            return f"time_cap: {self.time_cap} s reached"
        return None
