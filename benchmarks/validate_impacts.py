"""Reference runs of Tables 4-1, 4-2, 4-3 (600-sphere block, R = 0.1 m, granite Table 3-3).

    .venv/bin/python benchmarks/validate_impacts.py --out out/validation   # writes validation.md + JSONs
Each case is its own yade process; finished cases are kept and skipped on a rerun.
"""
import argparse
import json
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
YADE = [str(ROOT / ".venv/bin/python"), "/usr/bin/yade", "-n", "-j1", "-x", str(ROOT / "yade_scripts/impact.py")]

# (table, label, velocity, incidence, ground E, ground friction limit, reference fragment count)
CASES = [
    ("4-1", "V = 40 m/s", 40, 90, 20e9, None, 0), ("4-1", "V = 50 m/s", 50, 90, 20e9, None, 43),
    ("4-1", "V = 60 m/s", 60, 90, 20e9, None, 334),
    ("4-2", "θ = 30°", 60, 30, 20e9, None, 0), ("4-2", "θ = 60°", 60, 60, 20e9, None, 175),
    ("4-3", "E_grd = 1 GPa", 60, 90, 1e9, None, 0), ("4-3", "E_grd = 10 GPa", 60, 90, 10e9, None, 36),
    ("-", "30 m/s homogeneous", 30, 90, 20e9, None, 0),
    # sensitivity to a Coulomb limit on the ground's tangential force (SPEC §8; the reference states none)
    ("4-2", "θ = 30°, ground friction 0.6", 60, 30, 20e9, 0.6, 0),
    ("4-2", "θ = 30°, ground friction 0.3", 60, 30, 20e9, 0.3, 0),
    ("4-2", "θ = 60°, ground friction 0.6", 60, 60, 20e9, 0.6, 175),
]
# fractured blocks (§4.3.4: normal impact at 30 m/s on 20 GPa, where the homogeneous block stays intact):
# (label, pattern, persistence, aperture, reference fragment count)
FRACTURED = [("X 80 %", "X", 0.8, 0.0, 46), ("X 90 %", "X", 0.9, 0.0, 55), ("X 100 %", "X", 1.0, 0.0, 196),
             ("X 80 %, aperture 1 %", "X", 0.8, 0.01, 306), ("+ 90 %", "+", 0.9, 0.0, 224),
             ("+ 100 %", "+", 1.0, 0.0, 317)]


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--out", default="out/validation")
    ap.add_argument("--particles", type=int, default=600)
    a = ap.parse_args()
    out = Path(a.out)
    out.mkdir(parents=True, exist_ok=True)
    from rockdem.fractures import pattern
    jobs = []                                     # (table, label, reference, result file, impact options)
    for table, label, v, th, eg, mu, ref in CASES:
        opts = ["--velocity", str(v), "--incidence", str(th), "--ground-young", str(eg)]
        if mu is not None:
            opts += ["--ground-friction", str(mu)]
        f = out / f"t{table}_v{v}_th{th}_e{eg:.0e}{'' if mu is None else f'_mu{mu}'}.json"
        jobs.append((table, label, ref, f, opts))
    for label, pat, pers, ap_, ref in FRACTURED:
        tag = f"frac_{'X' if pat == 'X' else 'plus'}{int(round(100 * pers))}_ap{ap_}"
        ffile = out / f"{tag}.fractures.json"
        ffile.write_text(json.dumps(pattern(pat, pers, 0.1, ap_)))
        jobs.append(("4.3.4", f"{label} (30 m/s, 90°, 20 GPa)", ref, out / f"{tag}.json",
                     ["--velocity", "30", "--incidence", "90", "--ground-young", "20e9", "--fractures", str(ffile)]))
    rows = []
    for table, label, ref, f, opts in jobs:
        if not f.exists():
            cmd = YADE + opts + ["--particles", str(a.particles), "--out", str(f)]
            print(" ".join(cmd[4:]), flush=True)
            subprocess.run(cmd, check=True, stdout=subprocess.DEVNULL)
        r = json.loads(f.read_text())
        largest = r["fragments"][0]
        rows.append(f"| {table} | {label} | {ref} | {r['n_broken_off']} | {largest['n_particles']} | "
                    f"{largest['velocity'][2]:.1f} | {r['max_ground_stress'] / 1e6:.0f} | "
                    f"{100 * r['balance_error']:.2f} | {r['wall_time_s']:.0f} |")
    head = ("| table | case | reference fragments | ours: pieces broken off (fragments − 1) | largest fragment "
            "(particles) | its V_z (m/s) | peak particle ground stress (MPa) | balance error % | wall s |\n"
            "|---|---|---|---|---|---|---|---|---|")
    (out / "validation.md").write_text(head + "\n" + "\n".join(rows) + "\n")
    print(head)
    print("\n".join(rows))

if __name__ == "__main__":
    sys.exit(main())
