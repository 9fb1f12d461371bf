"""Summaries of a random experiment's repeats (packing seeds): the guide reports medians and ranges, never one
run."""
from __future__ import annotations

from typing import Iterable

import numpy as np


def median_range(values: Iterable[float]) -> dict:
    """Median, minimum, maximum and number of the repeats.

    >>> median_range([183, 141, 97])
    {'median': 141.0, 'min': 97.0, 'max': 183.0, 'n': 3}
    """
    v = np.asarray(list(values), dtype=float)
    return {"median": float(np.median(v)), "min": float(v.min()), "max": float(v.max()), "n": int(len(v))}
