"""From a §2 database frame to arrays: the 7 inputs, the learning features and the local-frame targets."""
from __future__ import annotations

import functools
import hashlib
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pandas as pd

from .schema import FRAGMENTED_THRESHOLD, INPUTS, MASS_COLS, N_LARGEST, VEL_COLS, check_frame, database_block_radius


@dataclass
class Dataset:
    """Usable impacts of a database, in the database's own (local, 0.1 m block) terms."""
    X: np.ndarray            # (n, 7) inputs in INPUTS order, SI units / degrees
    n_fragments: np.ndarray  # (n,) DEM fragment count
    fractions: np.ndarray    # (n, 10) mass of the 10 largest / block mass
    v_local: np.ndarray      # (n, 10, 3) their velocities in the local impact frame, m/s
    block_radius: float      # R_db, m
    content_sha256: str      # sha256 of the arrays above (identifies the training data)
    ks_kn: np.ndarray | None = None   # (n,) K_s/K_n of each impact (an input when the store varies it)
    n_particles: np.ndarray | None = None   # (n,) spheres in each impact's block (the count's ceiling)

    def __post_init__(self) -> None:
        if self.ks_kn is None:
            self.ks_kn = np.full(len(self.X), np.nan)
        if self.n_particles is None:
            self.n_particles = np.full(len(self.X), np.nan)

    @property
    def block_particles(self) -> float | None:
        """The one particle count of every block of the data, or None (unknown, or blocks differ)."""
        n = self.n_particles
        return float(n[0]) if len(n) and np.isfinite(n).all() and np.ptp(n) == 0 else None

    @property
    def varies_ks_kn(self) -> bool:
        return bool(np.ptp(self.ks_kn) > 1e-12 * max(abs(self.ks_kn).max(), 1e-300))

    def inputs(self, with_ks_kn: bool) -> np.ndarray:
        """The 7 inputs, plus K_s/K_n as an 8th column when the model takes it."""
        return np.column_stack([self.X, self.ks_kn]) if with_ks_kn else self.X

    def inputs_for(self, n_inputs: int) -> np.ndarray:
        """The inputs of a model with n_inputs columns: the 7, plus K_s/K_n when it is the model's 8th."""
        return self.inputs(n_inputs > self.X.shape[1])

    def fragmented(self, threshold: float = FRAGMENTED_THRESHOLD) -> np.ndarray:
        """Heavily fragmented: the largest fragment holds less than `threshold` of the block's mass."""
        return self.fractions[:, 0] < threshold

    def subset(self, rows: np.ndarray) -> "Dataset":
        return _dataset(self.X[rows], self.n_fragments[rows], self.fractions[rows], self.v_local[rows],
                        self.block_radius, self.ks_kn[rows], self.n_particles[rows])

    def concat(self, other: "Dataset") -> "Dataset":
        if other.block_radius != self.block_radius:
            raise ValueError(f"block radius differs: {self.block_radius} and {other.block_radius} m")
        return _dataset(*(np.concatenate([a, b]) for a, b in
                          ((self.X, other.X), (self.n_fragments, other.n_fragments),
                           (self.fractions, other.fractions), (self.v_local, other.v_local))),
                        self.block_radius, np.concatenate([self.ks_kn, other.ks_kn]),
                        np.concatenate([self.n_particles, other.n_particles]))


def concatenate(parts: list[Dataset]) -> Dataset:
    """The impacts of several Datasets of one block (e.g. the stores of one design), in order."""
    return functools.reduce(Dataset.concat, parts)


def _dataset(X: np.ndarray, n_fragments: np.ndarray, fractions: np.ndarray, v_local: np.ndarray,
             block_radius: float, ks_kn: np.ndarray | None = None, n_particles: np.ndarray | None = None) -> Dataset:
    ks_kn = np.full(len(X), np.nan) if ks_kn is None else np.asarray(ks_kn, dtype=float)
    n_particles = np.full(len(X), np.nan) if n_particles is None else np.asarray(n_particles, dtype=float)
    h = hashlib.sha256()
    for a in (X, n_fragments, fractions, v_local, np.array([block_radius])):
        h.update(np.ascontiguousarray(a, dtype=np.float64).tobytes())
    ds = Dataset(X, n_fragments, fractions, v_local, block_radius, "", ks_kn, n_particles)
    if ds.varies_ks_kn:          # a constant K_s/K_n leaves the hash of the 7-input data as it was
        h.update(np.ascontiguousarray(ks_kn, dtype=np.float64).tobytes())
    ds.content_sha256 = h.hexdigest()
    return ds


def from_frame(df: pd.DataFrame) -> Dataset:
    """Dataset of the rows with status 'ok' of a frame with the INTERFACES.md §2 columns."""
    ok = check_frame(df)
    X = ok[list(INPUTS)].to_numpy(dtype=float)
    mass = ok[MASS_COLS].to_numpy(dtype=float)
    block_mass = ok["block_mass"].to_numpy(dtype=float)
    v = np.stack([ok[cols].to_numpy(dtype=float) for cols in VEL_COLS], axis=1)
    ks_kn = ok["ks_kn"].to_numpy(dtype=float) if "ks_kn" in ok.columns else None
    n_particles = ok["n_particles"].to_numpy(dtype=float) if "n_particles" in ok.columns else None
    return _dataset(X, ok["n_fragments"].to_numpy(dtype=float), mass / block_mass[:, None],
                    v.reshape(len(ok), N_LARGEST, 3), database_block_radius(ok), ks_kn, n_particles)


def features(X: np.ndarray) -> np.ndarray:
    """Learning features of the 7 inputs: log10 of the moduli, strengths and speed (they span decades and
    act multiplicatively), the angles as they are, and log10 of the normal speed V sin θ that drives the
    contact stress."""
    X = np.asarray(X, dtype=float)
    logs = np.log10(X[:, [0, 1, 3, 4, 5]])
    v_normal = np.log10(X[:, 5] * np.sin(np.radians(X[:, 6])))
    return np.column_stack([logs, X[:, 2], X[:, 6], v_normal])


def read_database(path: str | Path) -> pd.DataFrame:
    """A database file as a §2 frame: HDF5 through database.store.read_frame (imported only here, so this
    package does not need the database package otherwise), or CSV with the same columns."""
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"database file {path} does not exist")
    if path.suffix.lower() == ".csv":
        return pd.read_csv(path)
    if path.suffix.lower() in (".h5", ".hdf5"):
        from database.store import read_frame
        return read_frame(path)
    raise ValueError(f"database file {path}: expected .h5/.hdf5 (database.store) or .csv")


