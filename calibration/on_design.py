"""One material calibrated on a structure's design (calibration.surrogate): at most three verified envelopes,
then every further breakage value (Brazilian strength, K_Ic, dynamic bands) simulated at the result for the
report; the result JSON has the keys of `calibration.run`'s, so every reader of a result takes either."""
from __future__ import annotations

import hashlib
import logging
import time
from dataclasses import asdict
from pathlib import Path
from typing import Callable

import numpy as np

from rockfrag.files import write_json_atomic
from rockfrag.version import code_version, repo_relative

from .breakage import breakage_targets, comparison_row
from .materials import load_material
from .run import _input_name, base_spec
from .strength import PARAMS, EnvelopeEvaluator
from .surrogate import CachedScene, check_specimen, compression, read_design_file, target_of, tension, verify

log = logging.getLogger("calibration")


def _further_values(run, mat: dict, base: dict, micro: dict) -> tuple[list, dict]:
    """The breakage scenes beside the design's direct tension, at `micro`: (targets, {name: simulated})."""
    objective, report = breakage_targets(mat, base)
    further = [t for t in objective + report if t.name != "tensile_strength"]
    # the search's evaluator builds their specs as for its own report (calibration.run)
    ev = EnvelopeEvaluator(run, {**base, **{k: v for k, v in micro.items() if k not in PARAMS}}, [0.0],
                           points=[t.point for t in further])
    results = ev.extras(np.array([micro[k] for k in PARAMS]))
    return further, {t.name: float(r["peak_stress"]) for t, r in zip(further, results)}


def run_on_design(material: str, design: str, out: str, scene: Callable[[dict], dict] | None = None) -> dict:
    """Calibrate `material` on the design file `design`; writes OUT/result_design.json and its plot. Runs are
    cached in the design's folder (`cache/`), shared by every material calibrated on it; `scene`: the
    simulator (default YADE)."""
    t0 = time.time()
    mat = load_material(material)
    structure, specimen, records = read_design_file(design)
    base = base_spec(mat)
    specimen = check_specimen(specimen, base)
    run = CachedScene(Path(design).parent / "cache", scene)
    tg = target_of(mat)
    chain = verify(run, structure, specimen, records, tg)
    for k, c in enumerate(chain):
        log.info("verification %d: m %.2f, gaps %s", k + 1, c["m"], {g: round(v, 4) for g, v in c["gaps"].items()})
    best = min(chain, key=lambda c: c["m"])
    micro = best["micro"]
    further, values = _further_values(run, mat, specimen, micro)
    i0 = int(np.argmin(tg.sigma3))
    simulated = {"young": best["young"], "poisson": best["poisson"], "ucs": best["sigma1"][i0],
                 "failure_strain": best.get("failure_strain"), "sigma1": best["sigma1"],
                 "tensile_strength": best["tensile_strength"], **values,
                 "young_error_rel": None if best["young"] is None else best["young"] / tg.young - 1,
                 "poisson_error": None if best["poisson"] is None else best["poisson"] - tg.poisson}
    rt = mat["resolved_targets"]
    comparison = {
        "young": comparison_row(tg.young, best["young"], tg.tol["young"], "relative", "Pa", "target"),
        "poisson": comparison_row(tg.poisson, best["poisson"], tg.tol["poisson"], "absolute", "", "target"),
        **{f"sigma1 at sigma3 = {s3 / 1e6:g} MPa": comparison_row(s1, sim, tg.tol["f"], "relative", "Pa", "target")
           for s3, s1, sim in zip(tg.sigma3, tg.sigma1, best["sigma1"])},
        "tensile_strength": comparison_row(tg.tensile, best["tensile_strength"], tg.tol["tensile"], "relative", "Pa",
                                           "target" if tg.tensile is not None else "reported"),
        # values the design's objective does not hold: compared with their targets where the file gives one
        **{t.name: comparison_row(t.value, values[t.name], t.tolerance, "relative", t.unit,
                                  "checked" if t.value is not None else "reported") for t in further}}
    digest = hashlib.sha256(Path(design).read_bytes()).hexdigest()
    result = {
        "material": mat["name"], "input_file": _input_name(mat["path"]), "optimiser": "design",
        "seed": int(specimen["seed"]),
        "micro_parameters": {**{k: micro[k] for k in ("young_c", "ks_kn", "cohesion", "friction_deg", "tensile")},
                             **({"softening": micro["softening"]} if "softening" in micro else {}),
                             "density": specimen["density"], **structure.scene()},
        "targets": {"young": tg.young, "poisson": tg.poisson, "sigma3": tg.sigma3.tolist(),
                    "sigma1": tg.sigma1.tolist(), "tensile_strength": tg.tensile, "tensile_test": rt.tensile_test,
                    "k_ic": rt.k_ic, "origin": rt.origin, "notes": rt.notes},
        "simulated": simulated, "comparison": comparison,
        "breakage_scenes": {"tensile_strength": tension(specimen, {}), **{t.name: t.point["spec"] for t in further}},
        "f": best["gaps"]["f"], "tol": tg.tol["f"], "converged": bool(best["met"]),
        "all_checked_met": bool(all(r["met"] for r in comparison.values() if r["met"] is not None)),
        "n_evaluations": len(chain), "history": [
            {"f": c["gaps"]["f"], "m": c["m"], "gaps": c["gaps"], "predicted": c["predicted"], **c["micro"]}
            for c in chain],
        "design": {"file": repo_relative(design), "sha256": digest, "structure": asdict(structure),
                   "points": len(records), "fit_rms": chain[-1]["fit_rms"]},
        "scene": specimen, "cache": {"hits": run.cache.hits, "misses": run.cache.misses},
        "wall_time_s": time.time() - t0, "code_version": code_version(), "made_by": run.cache.made_by,
    }
    outdir = Path(out)
    outdir.mkdir(parents=True, exist_ok=True)
    write_json_atomic(outdir / "result_design.json", result)
    from .plots import plot_result
    runs = [run(compression(specimen, micro, s3)) for s3 in tg.sigma3]          # cached: their curves
    plot_result(result, runs, outdir, "design")
    return result
