"""python -m calibration.summary RESULT.json ... : one markdown row per calibration result — targets met,
the breakage values (direct and Brazilian tensile strength, K_Ic) beside their targets, inside the fragmentation
database's input box (its sweep spec), and what it cost (docs/benchmarks/calibration.md)."""
from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from rockfrag.cli import run_main
from rockfrag.validation import InputError, check_path, read_toml

MICRO = ("young_c", "ks_kn", "cohesion", "friction_deg", "tensile")
DEFAULT_SPEC = "database/specs/v3_train.toml"
HEADER = ("| material | E target / sim (GPa) | ΔE | ν target / sim | Δν | f | σt target / sim (MPa) | K_Ic target / sim "
          "(MPa·m^½) | Brazilian (MPa) | E_c (GPa) | K_s/K_n | c (MPa) | φ (°) | T (MPa) | in the database's box? "
          "| met? | envelopes | simulation time (s) | warm start |\n|" + "---|" * 19)


def database_box(spec_path: str | Path) -> dict[str, tuple[float, float]]:
    """[low, high] of each micro-parameter in a database sweep spec: its [varied] range or its [fixed] value."""
    spec = read_toml(spec_path, "--spec")
    varied, fixed = spec.get("varied", {}), spec.get("fixed", {})
    box = {k: (float(varied[k]["low"]), float(varied[k]["high"])) if k in varied
           else (float(fixed[k]), float(fixed[k])) for k in MICRO if k in varied or k in fixed}
    if missing := [k for k in MICRO if k not in box]:
        raise InputError(f"--spec {spec_path}: no [varied] range or [fixed] value for {', '.join(missing)}")
    return box


def outside_box(mp: dict, box: dict[str, tuple[float, float]]) -> list[str]:
    """The micro-parameters outside the fragmentation database's input box (names)."""
    return [k for k in MICRO if not box[k][0] * (1 - 1e-9) <= mp[k] <= box[k][1] * (1 + 1e-9)]


def _seconds(res: dict) -> str:
    """The scenes' own run time summed over the envelopes (restart-proof); older results: the wall time."""
    t = res.get("envelope_simulation_time_s")
    return f"{t:.0f}" if t is not None else f"{res['wall_time_s']:.0f} (wall)"


def _breakage(res: dict, name: str) -> str:
    """target / simulated (MPa or MPa·m^½) of a breakage value, ✗ outside its tolerance; '—' when not simulated."""
    c = (res.get("comparison") or {}).get(name)
    if c is None or c.get("simulated") is None:
        return "—"
    target = "—" if c.get("target") is None else f"{c['target'] / 1e6:.2f}"
    return f"{target} / {c['simulated'] / 1e6:.2f}{' ✗' if c.get('met') is False else ''}"


def row(res: dict, box: dict[str, tuple[float, float]]) -> str:
    t, s, mp = res["targets"], res["simulated"], res["micro_parameters"]
    dE, dnu = s.get("young_error_rel"), s.get("poisson_error")
    out = outside_box(mp, box)
    warm = res.get("warm_start") or {}
    src = ", ".join(Path(p).parent.name for p in warm.get("from") or []) or "—"
    reused = " (sweep reused)" if warm.get("deformability_reused") else ""
    return (f"| {res['material']} | {t['young'] / 1e9:.1f} / {s['young'] / 1e9:.2f} | {dE:+.1%} | "
            f"{t['poisson']:.2f} / {s['poisson']:.3f} | {dnu:+.3f} | {res['f']:.4f} | "
            f"{_breakage(res, 'tensile_strength')} | {_breakage(res, 'k_ic')} | {_breakage(res, 'brazilian_strength')} | "
            f"{mp['young_c'] / 1e9:.2f} | "
            f"{mp['ks_kn']:.3f} | {mp['cohesion'] / 1e6:.1f} | {mp['friction_deg']:.1f} | {mp['tensile'] / 1e6:.1f} | "
            f"{'yes' if not out else 'no: ' + ', '.join(out)} | {'✓' if res['converged'] else '✗'} | "
            f"{res['n_evaluations']} | {_seconds(res)} | "
            f"{src}{reused} |")


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m calibration.summary", description=__doc__,
                                 formatter_class=argparse.ArgumentDefaultsHelpFormatter)
    ap.add_argument("results", nargs="+", help="result JSON files of `python -m calibration run`")
    ap.add_argument("--spec", default=DEFAULT_SPEC, help="the database sweep spec whose box the materials must be in")
    a = ap.parse_args(argv)
    box = database_box(check_path("--spec", a.spec))
    print(HEADER)
    for p in a.results:
        print(row(json.loads(check_path("results", p).read_text()), box))
    return 0


if __name__ == "__main__":
    sys.exit(run_main(lambda: main(), "python -m calibration.summary"))
