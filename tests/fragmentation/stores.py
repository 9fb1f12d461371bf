"""Small HDF5 impact stores (database/store.py format) holding a synthetic frame, for tests that read stores as
the DEM sweeps write them: one points spec (the frame's seven inputs and packing seeds), its records written by
database.store.write_store, so read_frame gives back the frame's rows with the point index."""
from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pandas as pd

from database.spec import load_spec
from database.store import write_store
from database.versions import Provenance
from fragmentation.schema import INPUTS, MASS_COLS, N_LARGEST, RADIUS_COLS, TABLE_5_2, VEL_COLS

FIXED = ("ks_kn", "ground_poisson", "block_radius", "n_particles", "density")


def _record(i: int, row: pd.Series) -> dict:
    rec = {"index": i, "seed": int(row["seed"]), "inputs": {k: float(row[k]) for k in INPUTS}
           | {k: (int(row[k]) if k == "n_particles" else float(row[k])) for k in FIXED},
           "status": str(row["status"]), "error": str(row["error"]), "code_version": "test-1",
           "runner_wall_time_s": 1.0, "cpu_time_s": 1.0, "result": None}
    if row["status"] != "ok":
        return rec
    n = int(row["n_fragments"])
    m = min(n, N_LARGEST)
    mass = row[MASS_COLS].to_numpy(float)[:m]
    vel = np.array([[row[c] for c in cols] for cols in VEL_COLS[:m]], dtype=float).reshape(m, 3)
    rec["result"] = {
        "n_fragments": n, "block_mass": float(row["block_mass"]), "block_radius": float(row["block_radius"]),
        "n_particles": int(row["n_particles"]), "balance_error": 0.0, "steps": 1, "dt": 1e-7, "wall_time_s": 1.0,
        "stop_reason": "synthetic", "energy_final": {t: 0.0 for t in ("kinetic", "strain", "friction", "damping",
                                                                      "cracking", "total")},
        "energy_time_final": 0.0, "parameters": "{}",
        "fragments": {"n_particles": np.maximum(1, np.rint(mass / row["block_mass"] * row["n_particles"])).astype(
            int).tolist(), "mass": mass.tolist(), "radius": row[RADIUS_COLS].to_numpy(float)[:m].tolist(),
            "velocity": vel.tolist()}}
    return rec


def write_frame_store(path: Path, frame: pd.DataFrame, name: str = "synthetic", skip: tuple[int, ...] = ()) -> Path:
    """path (.h5): the rows of a synthetic frame (fragmentation.synthetic) as the points 0, 1, ... of a points
    spec written beside it (path's stem + .toml/.csv); points in `skip` are left out (a store still being run)."""
    path = Path(path)
    header = list(INPUTS) + ["seed"]
    rows = [",".join(header)] + [",".join([repr(float(r[k])) for k in INPUTS] + [str(int(r["seed"]))])
                                 for _, r in frame.iterrows()]
    points = path.with_suffix(".csv")
    points.write_text("\n".join(rows) + "\n")
    first = frame.iloc[0]
    spec = {"name": name, "design": {"kind": "points", "points": points.name},
            "fixed": {k: (int(first[k]) if k == "n_particles" else float(first[k])) for k in FIXED},
            "varied": {k: {"low": min(TABLE_5_2[k][0], float(frame[k].min())),
                           "high": max(TABLE_5_2[k][1], float(frame[k].max()))} for k in INPUTS}}
    spec_path = path.with_suffix(".json")
    spec_path.write_text(json.dumps(spec))
    records = {i: _record(i, r) for i, (_, r) in enumerate(frame.iterrows()) if i not in skip}
    write_store(path, load_spec(spec_path), records, Provenance(("test-1",)))
    return path
