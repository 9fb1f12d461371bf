"""Calibration of the bonded DEM model: lab targets (direct or Hoek–Brown) -> micro-parameters (§3.4, §6.2.2)."""
