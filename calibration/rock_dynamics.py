"""Laboratory tables laid out as the rock-dynamics data (calibration/data/rock_dynamics: Rae et al. 2020, 2021):
read and checked, and turned into a material file (quasi-static targets, K_Ic, the SHPB tests as validation).

Units in the tables: MPa, GPa, mm, g/cm³, MPa·m^½ (as published); in material files and results: SI.
"""
from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pandas as pd

from rockfrag.validation import InputError

DATA_DIR = Path(__file__).resolve().parent / "data" / "rock_dynamics"
TESTS = DATA_DIR / "tests.csv"
PROPERTIES = DATA_DIR / "properties.csv"
SIEVE = DATA_DIR / "sieve.csv"
SOURCE = ("Rae et al., 'Dynamic compressive strength and fragmentation in felsic crystalline rocks' (2020) and "
          "'... in sedimentary and metasedimentary rocks' (2021); doi 10.5281/zenodo.3987223")

TESTS_COLUMNS = ("lithology", "test", "kind", "length_mm", "diameter_mm", "failed", "strength_mpa",
                 "strain_rate_per_s", "young_gpa", "poisson")
PROPERTIES_COLUMNS = ("lithology", "young_gpa", "poisson", "density_g_cm3", "porosity", "k_ic_mpa_sqrt_m")
SIEVE_COLUMNS = ("lithology", "test", "sieve_mm", "mass_percent")
KINDS = ("UCS", "SHPB")
FAILED = ("Y", "Yp", "N")          # failed, partly failed, intact
MIN_PARTICLES, MAX_PARTICLES = 50, 100_000
#: strain-rate bands (1/s) in which dynamic strengths are compared (the band's median)
BAND_EDGES = (0.0, 50.0, 100.0, 200.0, math.inf)


def _si(value: float, factor: float) -> float:
    """A table value in SI, without the float noise of the conversion (10 significant digits)."""
    return float(f"{float(value) * factor:.10g}")


def _read(path: str | Path, columns: tuple[str, ...], option: str) -> pd.DataFrame:
    p = Path(path)
    if not p.is_file():
        raise InputError(f"{option} = {str(path)!r}: no such file")
    try:
        df = pd.read_csv(p)
    except (pd.errors.ParserError, pd.errors.EmptyDataError, UnicodeDecodeError) as exc:
        raise InputError(f"{option} = {str(path)!r}: not a readable CSV table ({exc})") from None
    missing = [c for c in columns if c not in df.columns]
    if missing:
        raise InputError(f"{option} = {str(path)!r}: columns {missing} are missing (needed: {', '.join(columns)})")
    if df.empty:
        raise InputError(f"{option} = {str(path)!r}: the table has no rows")
    return df


def _numbers(df: pd.DataFrame, option: str, column: str, lo: float, hi: float, required: bool = True) -> None:
    """Refuse non-numbers and values outside (lo, hi] in a column (empty cells allowed unless required)."""
    values = pd.to_numeric(df[column], errors="coerce")
    bad = (values.isna() & df[column].notna()) | (values <= lo) | (values > hi)
    if required:
        bad |= values.isna()
    if bad.any():
        row = df.index[bad][0]
        raise InputError(f"{option}: row {row + 2} column {column} = {df.at[row, column]!r}: must be a number in "
                         f"({lo:g}, {hi:g}]{'' if required else ' or empty'}")
    df[column] = values


def read_tests(path: str | Path, option: str = "--lab") -> pd.DataFrame:
    """The test table: kind UCS or SHPB, failed Y/Yp/N, a strength where the specimen failed."""
    df = _read(path, TESTS_COLUMNS, option)
    for col, lo, hi, req in (("length_mm", 0, 1e4, True), ("diameter_mm", 0, 1e4, True),
                             ("strength_mpa", 0, 1e5, False), ("strain_rate_per_s", 0, 1e6, True),
                             ("young_gpa", 0, 1e4, False), ("poisson", 0, 0.5, False)):
        _numbers(df, option, col, lo, hi, req)
    for col, allowed in (("kind", KINDS), ("failed", FAILED)):
        bad = ~df[col].isin(allowed)
        if bad.any():
            row = df.index[bad][0]
            raise InputError(f"{option}: row {row + 2} column {col} = {df.at[row, col]!r}: must be one of "
                             f"{', '.join(allowed)}")
    no_strength = (df["failed"] != "N") & df["strength_mpa"].isna()
    if no_strength.any():
        row = df.index[no_strength][0]
        raise InputError(f"{option}: row {row + 2} ({df.at[row, 'test']}): failed = {df.at[row, 'failed']!r} "
                         "needs a strength_mpa")
    if df["test"].duplicated().any():
        raise InputError(f"{option}: test {df['test'][df['test'].duplicated()].iloc[0]!r} appears twice")
    return df


def read_properties(path: str | Path, option: str = "--properties") -> pd.DataFrame:
    df = _read(path, PROPERTIES_COLUMNS, option)
    for col, lo, hi in (("young_gpa", 0, 1e4), ("poisson", 0, 0.5), ("density_g_cm3", 0, 30), ("porosity", -1e-12, 1),
                        ("k_ic_mpa_sqrt_m", 0, 1e3)):
        _numbers(df, option, col, lo, hi, required=col != "k_ic_mpa_sqrt_m")
    return df


def read_sieve(path: str | Path, option: str = "--sieve") -> pd.DataFrame:
    df = _read(path, SIEVE_COLUMNS, option)
    _numbers(df, option, "sieve_mm", -1e-12, 1e4)
    _numbers(df, option, "mass_percent", -1e-12, 100 + 1e-9)
    return df


def rock_rows(df: pd.DataFrame, rock: str, option: str) -> pd.DataFrame:
    """The rows of one rock (column lithology), or InputError naming the rocks the table has."""
    rows = df[df["lithology"] == rock]
    if rows.empty:
        raise InputError(f"--rock = {rock!r}: not in {option} (rocks: {', '.join(sorted(df['lithology'].unique()))})")
    return rows


def slug(rock: str) -> str:
    """A material name from a rock name: 'Carrara marble' -> 'carrara_marble'."""
    return "".join(c if c.isalnum() else "_" for c in rock.lower()).strip("_")


def band(rate: float) -> int:
    """Index of the strain-rate band (BAND_EDGES) a rate (1/s) falls in."""
    return int(np.searchsorted(BAND_EDGES, rate, side="right") - 1)


def band_label(k: int) -> str:
    lo, hi = BAND_EDGES[k], BAND_EDGES[k + 1]
    return f"{lo:g}-{hi:g} /s" if math.isfinite(hi) else f">= {lo:g} /s"


def sieve_curve(sieve: pd.DataFrame, test: str) -> tuple[list[float], list[float]]:
    """One test's sieve classes, coarsest first: lower edges (m) and mass percent retained in each."""
    rows = sieve[sieve["test"] == test].sort_values("sieve_mm", ascending=False)
    return [_si(x, 1e-3) for x in rows["sieve_mm"]], [float(x) for x in rows["mass_percent"]]


def dynamic_tests(tests: pd.DataFrame, sieve: pd.DataFrame | None = None) -> dict[str, dict]:
    """The SHPB rows as material-file entries (SI): strain rate, strength (where failed), failed, specimen size,
    sieve classes where sieved."""
    out = {}
    for _, r in tests[tests["kind"] == "SHPB"].iterrows():
        entry = {"strain_rate": float(r["strain_rate_per_s"]), "failed": str(r["failed"]),
                 "length": _si(r["length_mm"], 1e-3), "diameter": _si(r["diameter_mm"], 1e-3)}
        if not pd.isna(r["strength_mpa"]):
            entry["strength"] = _si(r["strength_mpa"], 1e6)
        if sieve is not None:
            edges, percent = sieve_curve(sieve, r["test"])
            if edges:
                entry.update(sieve_m=edges, sieve_percent=percent)
        out[str(r["test"])] = entry
    return out


def material(tests: pd.DataFrame, properties: pd.DataFrame, rock: str, particles: int,
             dynamic_targets: bool = False, sieve: pd.DataFrame | None = None,
             sources: tuple[str, str] = ("tests.csv", "properties.csv"), design: dict | None = None) -> dict:
    """A material file (as a dict) for `rock`: E, ν and the UCS from its UCS rows (means; the UCS their median,
    the spread in the notes), density and K_Ic from the properties row; the specimen the UCS rows' mean size at
    `particles` particles, or with `design` (a design's specimen) that specimen scaled to the UCS rows' diameter
    (calibration.surrogate.similar_specimen); the SHPB rows under [dynamics] (targets only if dynamic_targets)."""
    rows = rock_rows(tests, rock, "--lab")
    ucs = rows[rows["kind"] == "UCS"]
    if ucs.empty or ucs["strength_mpa"].isna().all():
        raise InputError(f"--rock = {rock!r}: --lab has no UCS row with a strength for it")
    if ucs["young_gpa"].isna().all() or ucs["poisson"].isna().all():
        raise InputError(f"--rock = {rock!r}: --lab's UCS rows give no young_gpa or no poisson")
    prop = rock_rows(properties, rock, "--properties").iloc[0]
    length, diameter = _si(ucs["length_mm"].mean(), 1e-3), _si(ucs["diameter_mm"].mean(), 1e-3)
    strength = ucs["strength_mpa"].dropna()
    targets = {"young": _si(ucs["young_gpa"].mean(), 1e9), "poisson": _si(ucs["poisson"].mean(), 1.0),
               "sigma3": [0.0], "sigma1": [_si(strength.median(), 1e6)]}
    notes = {"ucs_rows": ucs["test"].tolist(), "ucs_range": [_si(strength.min(), 1e6), _si(strength.max(), 1e6)],
             "young_range": [_si(ucs["young_gpa"].min(), 1e9), _si(ucs["young_gpa"].max(), 1e9)]}
    if not pd.isna(prop["k_ic_mpa_sqrt_m"]):
        targets["k_ic"] = _si(prop["k_ic_mpa_sqrt_m"], 1e6)
        if "k_ic_sd" in prop and not pd.isna(prop["k_ic_sd"]):
            notes["k_ic_sd"] = _si(prop["k_ic_sd"], 1e6)
    shpb = rows[rows["kind"] == "SHPB"]
    specimen = {"radius": 0.5 * diameter, "height": length, "particles": int(particles), "seed": 0,
                "density": _si(prop["density_g_cm3"], 1e3), "interaction_range": 1.2}
    # a 0.2 m/s platen (the committed materials' 1 m/s puts a ρcv ≈ 11 MPa step into the specimen: a tenth of a
    # weak rock's UCS)
    scene = {"damping": 0.7, "strain_rate": round(0.2 / length, 3), "dt_safety": 0.6, "mode": "velocity",
             "boundary": "membrane", "interval": 100}
    if design is not None:
        from .surrogate import similar_specimen
        like = similar_specimen(design, specimen["radius"], specimen["density"])
        specimen = {k: like[k] for k in (*specimen, "porosity", "radius_ratio") if k in like}
        scene = {k: like[k] for k in scene}
    return {
        "name": slug(rock),
        "source": f"{rock}: {SOURCE}; {sources[0]} (UCS rows {', '.join(ucs['test'])}), {sources[1]}",
        "notes": notes,
        "targets": targets,
        "specimen": specimen,
        "scene": scene,
        "deformability": {"ks_kn": [0.05, 0.1, 0.2, 0.4, 0.8], "young_c_factors": [1.0],
                          "ks_kn_range": [0.05, 0.8], "strain_rate": round(0.1 / length, 4), "refine": 2,
                          "max_strain": 0.002},
        "strength": {"optimiser": "optuna-tpe", "tol": 0.05, "max_evaluations": 40, "cohesion": [5e6, 500e6],
                     "friction_deg": [20.0, 80.0], "tensile": [1e6, 150e6]},
        "dynamics": {"targets": bool(dynamic_targets), "tests": dynamic_tests(shpb, sieve)},
    }
