"""California quarry slope (§6.2): the bundled quarry scene (rockfall/scenes/quarry.toml) traced without and
with fragmentation, the block material from the pipeline's sandstone calibration (or a stand-in, flagged);
invasion areas, the barrier's design values, and whether small fragments cross the barrier faster and higher
than large ones (the reference's finding). Spread over the tracer's stochastic seeds (restitution, friction,
start velocity), each seed one pair of runs."""
from __future__ import annotations

import tomllib
from pathlib import Path

import numpy as np
import pandas as pd

from rockfall.compare import compare_runs
from rockfall.config import load_config
from rockfall.run import run as run_rockfall
from rockfall.scenes.quarry import PARAMS, make_scene
from rockfrag.stats import median_range
from rockfrag.validation import InputError

from .common import ROOT, fmt, load_case, write_outputs
from .steps_material import material_for_model


def _barrier(run_dir: Path) -> pd.DataFrame:
    path = run_dir / "barrier_crossings.csv"
    return pd.read_csv(path) if path.is_file() else pd.DataFrame(columns=["generation", "energy", "height", "speed", "mass"])


def run(case_path: Path, out_dir: Path) -> dict:
    case = load_case(case_path)
    model = ROOT / case["model"]["path"]
    if not model.is_file():
        raise InputError(f"model.path: fragmentation model '{model}' not found")
    mat = material_for_model(case, model)
    params = tomllib.loads(PARAMS.read_text())
    params["sources"]["blocks_per_cell"] = case["scene"]["blocks_per_cell"]
    paths = make_scene(out_dir / "scene", params)
    rows = []
    for seed in case["seeds"]:
        runs = {}
        for key, cfg_path in (("without", paths["quarry_intact"]), ("with", paths["quarry_fragmentation"])):
            cfg = load_config(cfg_path)
            cfg.seed = int(seed)
            if key == "with":
                fc = cfg.fragmentation
                fc.backend, fc.model, fc.clamp = "module", str(model.resolve()), True
                for k in ("young_c", "cohesion", "friction_deg", "tensile", "ks_kn"):
                    setattr(fc, k, mat[k])
            d = out_dir / f"seed{seed}" / key
            if not (d / "summary.json").is_file():
                run_rockfall(cfg, d, progress=False)
            runs[key] = d
        cmp_dir = out_dir / f"seed{seed}" / "comparison"
        cmp = compare_runs(runs["without"], runs["with"], cmp_dir, dtm=paths["dtm"])
        bw, bf = _barrier(runs["without"]), _barrier(runs["with"])
        frags = bf[bf["generation"] > 0]
        small = frags[frags["mass"] <= frags["mass"].median()] if len(frags) else frags
        large_frag = frags[frags["mass"] > frags["mass"].median()] if len(frags) else frags
        q = case["barrier"]["design_percentile"]
        rows.append({
            "seed": seed, "invasion_without_m2": cmp["invasion_area_without_m2"],
            "invasion_with_m2": cmp["invasion_area_with_m2"], "ratio": cmp["area_ratio_with_over_without"],
            "barrier_energy_without_kJ": np.percentile(bw["energy"], q) / 1e3 if len(bw) else np.nan,
            "barrier_energy_with_kJ": np.percentile(bf["energy"], q) / 1e3 if len(bf) else np.nan,
            "barrier_height_without_m": np.percentile(bw["height"], q) if len(bw) else np.nan,
            "barrier_height_with_m": np.percentile(bf["height"], q) if len(bf) else np.nan,
            "small_fragment_speed": small["speed"].median() if len(small) else np.nan,
            "large_fragment_speed": large_frag["speed"].median() if len(large_frag) else np.nan,
            "small_fragment_height": small["height"].median() if len(small) else np.nan,
            "large_fragment_height": large_frag["height"].median() if len(large_frag) else np.nan,
            "intact_speed": bw["speed"].median() if len(bw) else np.nan,
            "intact_height": bw["height"].median() if len(bw) else np.nan})
    df = pd.DataFrame(rows)
    df.to_csv(out_dir / "seeds.csv", index=False)
    stats = {c: median_range(df[c].dropna()) for c in df.columns if c != "seed" and df[c].notna().any()}
    n_faster = int((df["small_fragment_speed"] > df["large_fragment_speed"]).sum())
    n_higher = int((df["small_fragment_height"] > df["large_fragment_height"]).sum())
    faster, higher = n_faster == len(df), n_higher == len(df)      # agrees only when it holds for every seed
    q = case["barrier"]["design_percentile"]
    flag = "" if mat["calibrated"] else " — material is a stand-in, NOT calibrated"
    table = [f"| quantity | this package: median (min–max) over seeds {case['seeds']} | reference | agrees? | reason |",
             "|---|---|---|---|---|",
             f"| invasion area without fragmentation (m²) | {fmt(stats['invasion_without_m2'])} | field test zone (§6.2) | — | not compared: the scene is synthetic, not the surveyed slope |",
             f"| invasion area with fragmentation (m²) | {fmt(stats['invasion_with_m2'])} | larger with fragmentation | "
             f"{'yes' if df['ratio'].min() > 1 else 'no'} | ratio {fmt(stats['ratio'], 2)} |",
             f"| barrier energy, {q:g}th percentile, without / with (kJ) | {fmt(stats['barrier_energy_without_kJ'], 1)} / "
             f"{fmt(stats['barrier_energy_with_kJ'], 1)} | — | — | design value of this scene |",
             f"| barrier bounce height, {q:g}th percentile, without / with (m) | {fmt(stats['barrier_height_without_m'], 2)} / "
             f"{fmt(stats['barrier_height_with_m'], 2)} | — | — | design value of this scene |",
             f"| small fragments faster at the barrier than large ones (m/s) | small {fmt(stats['small_fragment_speed'], 1)}, "
             f"large {fmt(stats['large_fragment_speed'], 1)} | yes | {'yes' if faster else 'no'} | small faster in {n_faster} of {len(df)} seeds |",
             f"| small fragments higher at the barrier than large ones (m) | small {fmt(stats['small_fragment_height'], 2)}, "
             f"large {fmt(stats['large_fragment_height'], 2)} | yes | {'yes' if higher else 'no'} | small higher in {n_higher} of {len(df)} seeds |",
             f"\nmaterial: {mat['name']} from {mat['source']}{flag}; model {case['model']['path']}; "
             f"{case['scene']['blocks_per_cell']} block(s) per source cell; small/large = fragments crossing the barrier "
             f"below/above their median mass."]
    summary = {"case": "california", "material": mat, "model": case["model"]["path"], "seeds": rows,
               "stats": stats, "small_faster": faster, "small_higher": higher}
    write_outputs(out_dir, case, summary, table)
    return summary
