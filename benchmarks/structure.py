"""The bonded model's structure chosen by measurement: the rule of docs/decisions.md D-075.

    python -m benchmarks structure design --variant R1.2 [--out out/structure] [--workers 1]
    python -m benchmarks structure verify --variant R1.2 [--materials granite ...] [--workers 1]
    python -m benchmarks structure cost [--variants R1.2 R1.1 ...] [--seeds 1 2 3 4 5]
    python -m benchmarks structure table [--out out/structure] [--summary FILE.json]

design: each variant's design (calibration.surrogate: a scrambled Sobol design over c/T, φ, K_s/K_n [, the
softening ratio], each point at σ3 = 0, 0.05, 0.15, 0.4 × its UCS and in direct tension). verify: each
material calibrated on it (at most three verified envelopes). cost: 600-sphere impacts at 20 m/s normal on 20 GPa with each variant's
granite. Every simulation is one cached JSON (calibration.cache): a killed run resumes where it stopped.
"""
from __future__ import annotations

import argparse
import json
import subprocess
import sys
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import numpy as np

from calibration.materials import load_material
from calibration.run import base_spec
from calibration.surrogate import CachedScene, Structure, Target, make_design, read_design_file, target_of, verify
from rockdem.packing import PackingSpec, make_packing
from rockfrag.files import write_json_atomic
from rockfrag.stats import median_range
from rockfrag.yade import scene_command

ROOT = Path(__file__).resolve().parents[1]
MATERIALS = ("granite", "lac_du_bonnet", "sandstone", "marble_high", "marble_low", "quartzite_intact",
             "quartzite_mass")
#: σt targets of D-075 for files without `tensile_strength`: Table 3-5 (Brazilian); Hoek–Brown s σ_ci / m_b
TENSILE_FALLBACK = {"lac_du_bonnet": (9.3e6, "Table 3-5, Brazilian"),
                    "quartzite_mass": (3.39e6, "Hoek–Brown s·σ_ci/m_b of its targets")}
UCS_OVER_TENSILE = 12.0                        # the reference's representative intact-rock ratio (§3.4.4)
IMPACT = ["--n-particles", "600", "--block-radius", "0.1", "--velocity", "20", "--incidence-deg", "90",
          "--ground-young", "20e9", "--density", "2600"]

VARIANTS = {"R1.2": Structure(1.2), "R1.1": Structure(1.1), "R1.4": Structure(1.4), "R1.5": Structure(1.5),
            "S1.2": Structure(1.2, softening=True), "D1.2": Structure(1.2, porosity=0.3),
            "W1.2": Structure(1.2, radius_ratio=2.5)}
BASELINE = "R1.2"


def specimen() -> dict:
    """The calibration's scene of every variant (calibration/materials/granite.toml: 600 spheres, 139.4 ×
    278.8 mm); the variant's structure is added by the design."""
    return base_spec(load_material("granite"))


def target(name: str) -> Target:
    """A material's targets with D-075's σt where its file gives none (Lac du Bonnet is scored on the
    calibration specimen like the others)."""
    tg = target_of(load_material(name))
    if tg.tensile is None:
        t3 = float(tg.sigma1[np.argmin(tg.sigma3)])
        tg.tensile, tg.tensile_source = TENSILE_FALLBACK.get(name, (t3 / UCS_OVER_TENSILE, "UCS/12 (§3.4.4)"))
    return tg


# ---------------------------------------------------------------------- the rule
def choose(rows: dict[str, dict], baseline_cost: float, gate: float = 1.5) -> str | None:
    """D-075: among the variants costing ≤ gate × the baseline's, the most materials met; ties by Lac du Bonnet met,
    then by (material, target) pairs met, then by the lower cost. rows[v]: met (list of materials),
    targets_met (int), cost (median CPU s)."""
    eligible = [v for v, r in rows.items() if r.get("cost") is not None and r["cost"] <= gate * baseline_cost]
    if not eligible:
        return None
    return min(eligible, key=lambda v: (-len(rows[v]["met"]), "lac_du_bonnet" not in rows[v]["met"],
                                        -rows[v]["targets_met"], rows[v]["cost"]))


# ---------------------------------------------------------------------- commands
def _variant_dir(out: Path, name: str) -> Path:
    d = out / name
    d.mkdir(parents=True, exist_ok=True)
    return d


def cmd_design(out: Path, name: str, workers: int) -> list[dict]:
    d = make_design(CachedScene(out / "cache"), VARIANTS[name], specimen(), workers,
                    report=lambda s: print(f"{name}: {s}", file=sys.stderr, flush=True))
    write_json_atomic(_variant_dir(out, name) / "design.json", d)
    return d["records"]


def cmd_verify(out: Path, name: str, materials: list[str], workers: int) -> dict:
    variant, run = VARIANTS[name], CachedScene(out / "cache")
    _, base, records = read_design_file(out / name / "design.json")
    path = out / name / "verify.json"
    done = json.loads(path.read_text()) if path.exists() else {}

    def one(mat: str) -> tuple[str, list[dict]]:
        chain = verify(run, variant, base, records, target(mat))
        best = min(chain, key=lambda c: c["m"])
        print(f"{name} {mat}: m {[round(c['m'], 2) for c in chain]}, best gaps "
              f"{ {k: round(v, 3) for k, v in best['gaps'].items()} }", file=sys.stderr, flush=True)
        return mat, chain

    with ThreadPoolExecutor(max_workers=workers) as pool:
        for mat, chain in pool.map(one, materials):
            done[mat] = chain
            write_json_atomic(path, done)
    return done


def granite_micro(out: Path, name: str) -> dict:
    """The variant's verified granite point of least m (D-075's cost input)."""
    chain = json.loads((out / name / "verify.json").read_text())["granite"]
    return min(chain, key=lambda c: c["m"])["micro"]


def impact_options(variant: Structure, micro: dict) -> list[str]:
    opts = IMPACT + ["--young-c", micro["young_c"], "--ks-kn", micro["ks_kn"], "--cohesion", micro["cohesion"],
                     "--friction-deg", micro["friction_deg"], "--tensile", micro["tensile"],
                     "--interaction-range", variant.interaction_range, "--porosity", variant.porosity,
                     "--radius-ratio", variant.radius_ratio]
    if "softening" in micro:
        opts += ["--softening", micro["softening"]]
    return [str(o) for o in opts]


def cmd_cost(out: Path, names: list[str], seeds: list[int]) -> dict:
    """One impact at a time, the variants interleaved per seed; the dem-2 granite on the dem-2 structure (the baseline)."""
    baseline = json.loads((ROOT / "calibration/results/dem-2/granite/result.json").read_text())["micro_parameters"]
    cases = {"baseline": (VARIANTS[BASELINE], baseline)} | {n: (VARIANTS[n], granite_micro(out, n)) for n in names}
    for v, _ in cases.values():                 # packings made beforehand: the timing is the impact's
        for s in seeds:
            make_packing(PackingSpec("sphere", 0.1, 0.0, 600, porosity=v.porosity, radius_ratio=v.radius_ratio,
                                     seed=s))
    d = _variant_dir(out, "cost")
    for s in seeds:
        for case, (v, micro) in cases.items():
            path = d / f"{case}_seed{s}.json"
            if path.exists():
                continue
            cmd = scene_command("impact", [*impact_options(v, micro), "--seed", str(s), "--out", str(path)],
                                interpreter=sys.executable)
            p = subprocess.run(cmd, capture_output=True, text=True)
            print(f"cost {case} seed {s}: exit {p.returncode} {p.stdout.strip()[-160:]}", file=sys.stderr,
                  flush=True)
    return {case: median_range([json.loads(p.read_text())["cpu_time_s"] for p in sorted(d.glob(f"{case}_seed*.json"))])
            for case in cases if any(d.glob(f"{case}_seed*.json"))}


def summary(out: Path) -> dict:
    """Per variant: what the design reached, each material's best verified point, the cost, and the choice."""
    cost_dir = out / "cost"
    costs = {}
    for case in ["baseline", *VARIANTS]:
        files = sorted(cost_dir.glob(f"{case}_seed*.json"))
        if files:
            rs = [json.loads(p.read_text()) for p in files]
            costs[case] = {**median_range([r["cpu_time_s"] for r in rs]),
                           "n_fragments": median_range([r["n_fragments"] for r in rs]),
                           "steps": median_range([r["steps"] for r in rs])}
    rows = {}
    for name in VARIANTS:
        if not (out / name / "design.json").exists():
            continue
        recs = read_design_file(out / name / "design.json")[2]
        ratio = [r["u"] / r["t"] for r in recs]
        low = [r["g"][0] / r["s"][0] for r in recs]
        high = [(r["g"][2] - r["g"][1]) / (r["s"][2] - r["s"][1]) for r in recs]
        row = {"design_points": len(recs), "bonds_per_particle": median_range([r["bonds_per_particle"] for r in recs]),
               "porosity": recs[0]["porosity"], "ucs_over_tensile": median_range(ratio),
               "slope_low": median_range(low), "slope_high": median_range(high),
               "poisson": median_range([r["nu"] for r in recs]), "materials": {}, "met": [], "targets_met": 0,
               "cost": costs.get(name, {}).get("median")}
        vpath = out / name / "verify.json"
        for mat, chain in (json.loads(vpath.read_text()) if vpath.exists() else {}).items():
            best = min(chain, key=lambda c: c["m"])
            row["materials"][mat] = {"met": best["met"], "m": best["m"], "gaps": best["gaps"],
                                     "verifications": len(chain), "micro": best["micro"],
                                     "tensile_target": target(mat).tensile}
            row["met"] += [mat] if best["met"] else []
            row["targets_met"] += sum(v <= 1.0 for v in best["normalised"].values())
        rows[name] = row
    baseline = costs.get("baseline", {}).get("median")
    choice = choose(rows, baseline) if baseline else None
    return {"variants": rows, "cost": costs, "baseline_cost": baseline, "choice": choice}


def table(s: dict) -> str:
    lines = ["| variant | K | UCS/σt | slope σ3/UCS 0–0.05 | slope 0.15–0.4 | ν | materials met | targets met "
             "| impact CPU s | × baseline |", "|---|---|---|---|---|---|---|---|---|---|"]
    r3 = lambda q, fmt: f"{q['median']:{fmt}} ({q['min']:{fmt}}–{q['max']:{fmt}})"
    for name, r in s["variants"].items():
        c = s["cost"].get(name)
        lines.append(f"| {name} | {r['bonds_per_particle']['median']:.1f} | {r3(r['ucs_over_tensile'], '.1f')} | "
                     f"{r3(r['slope_low'], '.1f')} | {r3(r['slope_high'], '.1f')} | {r3(r['poisson'], '.2f')} | "
                     f"{len(r['met'])}/{len(r['materials'])} ({', '.join(r['met']) or '–'}) | {r['targets_met']} | "
                     + (f"{r3(c, '.1f')} | {c['median'] / s['baseline_cost']:.2f} |" if c and s["baseline_cost"]
                        else "– | – |"))
    lines += ["", "| variant | " + " | ".join(MATERIALS) + " |", "|---|" + "---|" * len(MATERIALS)]
    for name, r in s["variants"].items():
        cells = []
        for mat in MATERIALS:
            b = r["materials"].get(mat)
            cells.append("–" if b is None else ("✓" if b["met"] else f"m {b['m']:.1f}") +
                         ("" if b is None else f" (ΔE {100 * b['gaps']['young']:+.0f} %, Δν {b['gaps']['poisson']:+.3f}, "
                                               f"f {b['gaps']['f']:.3f}, Δσt {100 * b['gaps']['tensile']:+.0f} %)"))
        lines.append(f"| {name} | " + " | ".join(cells) + " |")
    if s["baseline_cost"]:
        lines.append(f"\nbaseline: {r3(s['cost']['baseline'], '.1f')} CPU s; choice by D-075: {s['choice']}")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m benchmarks structure", description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    sub = ap.add_subparsers(dest="cmd", required=True)
    for c in ("design", "verify", "cost", "table"):
        p = sub.add_parser(c)
        p.add_argument("--out", default="out/structure")
        if c in ("design", "verify"):
            p.add_argument("--variant", required=True, choices=list(VARIANTS))
            p.add_argument("--workers", type=int, default=1)
        if c == "verify":
            p.add_argument("--materials", nargs="+", default=list(MATERIALS), choices=list(MATERIALS))
        if c == "cost":
            p.add_argument("--variants", nargs="+", default=list(VARIANTS), choices=list(VARIANTS))
            p.add_argument("--seeds", type=int, nargs="+", default=[1, 2, 3, 4, 5])
        if c == "table":
            p.add_argument("--summary", help="also write the summary JSON here")
    a = ap.parse_args(argv)
    out = Path(a.out)
    out.mkdir(parents=True, exist_ok=True)
    if a.cmd == "design":
        cmd_design(out, a.variant, a.workers)
    elif a.cmd == "verify":
        cmd_verify(out, a.variant, a.materials, a.workers)
    elif a.cmd == "cost":
        print(json.dumps(cmd_cost(out, a.variants, a.seeds), indent=1))
    else:
        s = summary(out)
        if a.summary:
            write_json_atomic(a.summary, s)
        print(table(s))
    return 0


if __name__ == "__main__":
    sys.exit(main())
