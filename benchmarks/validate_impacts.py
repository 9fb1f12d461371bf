"""Reference runs of Tables 4-1, 4-2, 4-3 (600-sphere block, R = 0.1 m, granite Table 3-3) over packing seeds.

    .venv/bin/python -m benchmarks validate_impacts --out out/validation --seeds 1 2 3 4 5 [IMPACT OPTIONS]
Writes validation.md (median and range over the seeds of each output beside the reference's single value, and
the energy partition of Fig. 4-12: cracking, friction and damping work over the initial energy), validation.png
(the same counts and work terms) and one JSON per case and seed. Further options go to every impact unchanged (the structure under test, e.g.
`--interaction-range 1.5 --softening 2`; the micro-parameters stay Table 3-3's unless given). Each run is its own yade process; finished runs are kept and skipped on a rerun.
"""
import argparse
import json
import statistics
import subprocess
import sys
from pathlib import Path
from rockfrag.yade import scene_command

ROOT = Path(__file__).resolve().parents[1]
YADE = scene_command("impact")

# (table, label, velocity, incidence, ground E, ground friction limit (None: the default), reference fragment count);
# the ground's tangential assumptions are compared in benchmarks.oblique_ground
CASES = [
    ("4-1", "V = 40 m/s", 40, 90, 20e9, None, 0), ("4-1", "V = 50 m/s", 50, 90, 20e9, None, 43),
    ("4-1", "V = 60 m/s", 60, 90, 20e9, None, 334),
    ("4-2", "θ = 30°", 60, 30, 20e9, None, 0), ("4-2", "θ = 60°", 60, 60, 20e9, None, 175),
    ("4-3", "E_grd = 1 GPa", 60, 90, 1e9, None, 0), ("4-3", "E_grd = 10 GPa", 60, 90, 10e9, None, 36),
    ("-", "30 m/s homogeneous", 30, 90, 20e9, None, 0),
]
# fractured blocks (§4.3.4: normal impact at 30 m/s on 20 GPa, where the homogeneous block stays intact):
# (label, pattern, persistence, aperture, reference fragment count)
FRACTURED = [("X 80 %", "X", 0.8, 0.0, 46), ("X 90 %", "X", 0.9, 0.0, 55), ("X 100 %", "X", 1.0, 0.0, 196),
             ("X 80 %, aperture 1 %", "X", 0.8, 0.01, 306), ("+ 90 %", "+", 0.9, 0.0, 224),
             ("+ 100 %", "+", 1.0, 0.0, 317)]


def spread(values, fmt: str = "{:.0f}") -> str:
    """median (min–max) of one output over the seeds."""
    return f"{fmt.format(statistics.median(values))} ({fmt.format(min(values))}–{fmt.format(max(values))})"


def table_row(table: str, label: str, reference: int, runs: list[dict]) -> str:
    """One case over its seeds: pieces, the largest fragment, the peak ground stress and Fig. 4-12's work terms."""
    work = {k: [r["energy"]["final"][k] / r["energy"]["initial"] for r in runs]
            for k in ("cracking", "friction", "damping")}
    return (f"| {table} | {label} | {reference} | {spread([r['n_broken_off'] for r in runs])} | "
            f"{spread([r['fragments'][0]['mass'] / r['block_mass'] for r in runs], '{:.2f}')} | "
            f"{spread([r['fragments'][0]['velocity'][2] for r in runs], '{:.1f}')} | "
            f"{spread([r['max_ground_stress'] / 1e6 for r in runs])} | "
            f"{' | '.join(spread(work[k], '{:.2f}') for k in work)} | "
            f"{100 * max(r['balance_error'] for r in runs):.2f} | "
            f"{statistics.median(r['cpu_time_s'] for r in runs):.1f} |")


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--out", default="out/validation")
    ap.add_argument("--particles", type=int, default=600)
    ap.add_argument("--seeds", type=int, nargs="+", default=[1, 2, 3, 4, 5])
    ap.add_argument("--density", type=float, default=2600.0)
    ap.add_argument("--fractured", action="store_true", help="also the fractured blocks of §4.3.4")
    a, structure = ap.parse_known_args(argv)
    out = Path(a.out)
    out.mkdir(parents=True, exist_ok=True)
    from rockdem.fractures import pattern
    jobs = []                                     # (table, label, reference, result stem, impact options)
    for table, label, v, th, eg, mu, ref in CASES:
        opts = ["--velocity", str(v), "--incidence-deg", str(th), "--ground-young", str(eg)]
        if mu is not None:
            opts += ["--ground-friction", str(mu)]
        jobs.append((table, label, ref, f"t{table}_v{v}_th{th}_e{eg:.0e}{'' if mu is None else f'_mu{mu}'}", opts))
    for label, pat, pers, ap_, ref in (FRACTURED if a.fractured else []):
        tag = f"frac_{'X' if pat == 'X' else 'plus'}{int(round(100 * pers))}_ap{ap_}"
        ffile = out / f"{tag}.fractures.json"
        ffile.write_text(json.dumps(pattern(pat, pers, 0.1, ap_)))
        jobs.append(("4.3.4", f"{label} (30 m/s, 90°, 20 GPa)", ref, tag,
                     ["--velocity", "30", "--incidence-deg", "90", "--ground-young", "20e9", "--fractures", str(ffile)]))
    rows, cases = [], []
    for table, label, ref, stem, opts in jobs:
        runs = []
        for seed in a.seeds:
            f = out / f"{stem}_s{seed}.json"
            if not f.exists():
                cmd = YADE + opts + structure + ["--n-particles", str(a.particles), "--seed", str(seed),
                                     "--density", str(a.density), "--out", str(f)]
                print(" ".join(cmd[4:]), flush=True)
                subprocess.run(cmd, check=True, stdout=subprocess.DEVNULL)
            runs.append(json.loads(f.read_text()))
        rows.append(table_row(table, label, ref, runs))
        cases.append((f"{table} {label}", ref, runs))
    head = (f"| table | case | reference fragments | ours: pieces broken off (fragments − 1), median (range) over "
            f"{len(a.seeds)} seeds | largest fragment's mass fraction | its V_z (m/s) | peak particle ground stress "
            f"(MPa) | cracking / E0 | friction / E0 | damping / E0 | balance error % (max) | CPU s (median) |\n"
            f"|---|---|---|---|---|---|---|---|---|---|---|---|")
    (out / "validation.md").write_text(f"impact options: {' '.join(structure) or 'the defaults'}\n\n" + head + "\n"
                                       + "\n".join(rows) + "\n")
    plot(cases, out / "validation.png")
    print(head)
    print("\n".join(rows))
    return 0


def plot(cases: list[tuple[str, int, list[dict]]], path: Path) -> None:
    """Pieces broken off against the reference's count (median and range over the seeds), and Fig. 4-12's
    work terms over E0 (medians) per case."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np
    y = np.arange(len(cases))
    fig, (a, b) = plt.subplots(1, 2, figsize=(12, 0.45 * len(cases) + 1.5), sharey=True)
    for k, (label, ref, runs) in enumerate(cases):
        n = [r["n_broken_off"] for r in runs]
        a.plot([min(n), max(n)], [k, k], color="C0", lw=3, alpha=0.5)
        a.plot(statistics.median(n), k, "o", color="C0", label="ours: median, range" if k == 0 else None)
        a.plot(ref, k, "kx", label="reference" if k == 0 else None)
    a.set_yticks(y, [c[0] for c in cases])
    a.invert_yaxis()
    a.set_xscale("symlog", linthresh=10)
    a.set_xlim(0, 1.3 * max([c[1] for c in cases] + [r["n_broken_off"] for c in cases for r in c[2]] + [10]))
    a.set_xlabel("pieces broken off (fragments − 1)")
    a.legend(loc="upper center", bbox_to_anchor=(0.5, -0.35), ncol=2)
    left = np.zeros(len(cases))
    for term, colour in (("cracking", "C3"), ("friction", "C1"), ("damping", "C2")):
        w = np.array([statistics.median(r["energy"]["final"][term] / r["energy"]["initial"] for r in runs)
                      for _, _, runs in cases])
        b.barh(y, w, left=left, color=colour, label=term)
        left += w
    b.set_xlabel("work / E0 (medians; Fig. 4-12)")
    b.legend(loc="upper center", bbox_to_anchor=(0.5, -0.35), ncol=3)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


if __name__ == "__main__":
    sys.exit(main())
