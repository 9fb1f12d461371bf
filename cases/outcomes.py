"""Outcome measures of one DEM impact record, and the agreement rule of a case file: each scenario's `agrees`
table gives [low, high] for named measures; a scenario agrees when every measure's median lies inside."""
from __future__ import annotations

import numpy as np

from rockfrag.stats import median_range


def measures(r: dict) -> dict[str, float]:
    m = np.sort([f["mass"] for f in r["fragments"]])[::-1] / r["block_mass"]
    n_big = [f["n_particles"] for f in sorted(r["fragments"], key=lambda f: -f["mass"])]
    v1 = np.linalg.norm(sorted(r["fragments"], key=lambda f: -f["mass"])[0]["velocity"])
    return {"n_fragments": float(r["n_fragments"]),
            "fragments_per_particle": r["n_fragments"] / r["n_particles"],
            "largest_fraction": float(m[0]), "top2_fraction": float(m[:2].sum()),
            "largest_particles": float(n_big[0]), "largest_speed": float(v1),
            "balance_error": float(r["balance_error"])}


def summarise(records: list[dict]) -> dict[str, dict]:
    per = [measures(r) for r in records]
    return {k: median_range(p[k] for p in per) for k in per[0]}


def agreement(stats: dict[str, dict], rule: dict[str, list[float]]) -> tuple[bool, str]:
    """(agrees, reason) of the medians against the rule's bands."""
    tol = 1e-9      # a mass fraction of 1 may sum to 1 + 1e-16
    misses = [f"{k} median {stats[k]['median']:.3g} outside [{lo:g}, {hi:g}]" for k, (lo, hi) in rule.items()
              if not lo - tol <= stats[k]["median"] <= hi + tol]
    return (not misses, "; ".join(misses) if misses else "all medians inside the bands: " +
            ", ".join(f"{k} in [{lo:g}, {hi:g}]" for k, (lo, hi) in rule.items()))
