"""python -m calibration.summary RESULT.json ... : one markdown row per calibration result — targets met,
inside the database's input box (Table 5-2), and what it cost (docs/benchmarks/calibration.md)."""
from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from rockfrag.cli import run_main
from rockfrag.validation import check_path

#: K_s/K_n of the database (Table 5-2 holds it fixed; database/specs/*.toml: ks_kn = 0.15)
DATABASE_KS_KN = 0.15
HEADER = ("| material | E target / sim (GPa) | ΔE | ν target / sim | Δν | f | E_c (GPa) | K_s/K_n | c (MPa) | φ (°) "
          "| T (MPa) | in Table 5-2? | met? | envelopes | simulation time (s) | warm start |\n|" + "---|" * 16)


def outside_box(mp: dict) -> list[str]:
    """The micro-parameters outside the fragmentation database's input box (names), K_s/K_n included."""
    from fragmentation.schema import TABLE_5_2
    out = [k for k in ("young_c", "cohesion", "friction_deg", "tensile")
           if not TABLE_5_2[k][0] <= mp[k] <= TABLE_5_2[k][1]]
    return out + ([] if abs(mp["ks_kn"] - DATABASE_KS_KN) < 1e-9 else ["ks_kn"])


def _seconds(res: dict) -> str:
    """The scenes' own run time summed over the envelopes (restart-proof); older results: the wall time."""
    t = res.get("envelope_simulation_time_s")
    return f"{t:.0f}" if t is not None else f"{res['wall_time_s']:.0f} (wall)"


def row(res: dict) -> str:
    t, s, mp = res["targets"], res["simulated"], res["micro_parameters"]
    dE, dnu = s.get("young_error_rel"), s.get("poisson_error")
    out = outside_box(mp)
    warm = res.get("warm_start") or {}
    src = ", ".join(Path(p).parent.name for p in warm.get("from") or []) or "—"
    reused = " (sweep reused)" if warm.get("deformability_reused") else ""
    return (f"| {res['material']} | {t['young'] / 1e9:.1f} / {s['young'] / 1e9:.2f} | {dE:+.1%} | "
            f"{t['poisson']:.2f} / {s['poisson']:.3f} | {dnu:+.3f} | {res['f']:.4f} | {mp['young_c'] / 1e9:.2f} | "
            f"{mp['ks_kn']:.3f} | {mp['cohesion'] / 1e6:.1f} | {mp['friction_deg']:.1f} | {mp['tensile'] / 1e6:.1f} | "
            f"{'yes' if not out else 'no: ' + ', '.join(out)} | {'✓' if res['converged'] else '✗'} | "
            f"{res['n_evaluations']} | {_seconds(res)} | "
            f"{src}{reused} |")


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m calibration.summary", description=__doc__,
                                 formatter_class=argparse.ArgumentDefaultsHelpFormatter)
    ap.add_argument("results", nargs="+", help="result JSON files of `python -m calibration run`")
    a = ap.parse_args(argv)
    print(HEADER)
    for p in a.results:
        print(row(json.loads(check_path("results", p).read_text())))
    return 0


if __name__ == "__main__":
    sys.exit(run_main(lambda: main(), "python -m calibration.summary"))
