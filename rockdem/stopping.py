"""When an impact run stops (§4.3.5: the fragments right after the impact): a rule over the energy samples.

Kept apart from the scene so that a benchmark can replay the samples of one long run under other tolerances
(the dynamics do not depend on the rule until it stops the run).
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Optional


@dataclass
class Sample:
    """What the rule sees at one energy sample."""
    time: float
    cracks: int
    kinetic: float
    touched: bool               # the block has touched the ground
    first_contact: float
    last_contact: float
    n_contacts: int
    total_force: float          # Σ F_n of the ground now
    peak_force: float           # its maximum so far


class StopRule:
    """Stop once the block has left the ground (or the ground has stopped pushing) and breakage has died out.

    The window is the contact time so far, at least `quiet` and at most 4·quiet. Breakage has died out when
    the window added at most crack_tolerance of the cracks; the ground has stopped pushing when its force is
    below 1e-3 of its peak (measured: at 600 and 2,500 spheres this holds long before the cracks stop, so the
    crack tolerance decides the run time, BENCHMARKS.md).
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
