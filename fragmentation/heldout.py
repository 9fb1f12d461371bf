"""Judging predicted distributions on a held-out set with repeat seeds.

Held-out impacts are grouped into points (equal inputs; the repeats differ by their packing seed). Judged
outputs (OUTPUT_NAMES): the fragment count, the three largest mass fractions and the three local velocity
components of the three largest fragments (DEM frame before Eq. 5-6; intact blocks included: a point
method's intact row is fraction 1 at zero velocity).

Per output, over all points and all their seeds' outcomes y:
- CRPS: E|X − y| − ½ E|X − X'| over the method's samples X (a point forecast has CRPS = |x − y|);
- coverage: the share of y inside the method's 10-90 % sample interval (ideal 0.8; a point forecast —);
  beside it the randomised coverage, the expected share of randomised PITs in [0.1, 0.9]: outcomes on an atom
  of the forecast (a count of 1 or of every particle, an intact fraction of 1) are all inside an interval that
  reaches the atom, so a calibrated forecast with atoms has a plain coverage above 0.8 but a randomised one
  of 0.8 (distribution.randomised_coverage);
- median error: mean |median prediction − y|, beside the DEM's own seed scatter, the mean absolute
  deviation of the seeds about their median (`seed MAD`, the floor no model beats); the ratio's
  target is ≤ 1.5;
- stage 1: heavily fragmented or not by the majority of the seeds against the method's call (for samples:
  the majority of its samples).
Rows: the distributional model, the point methods given, the 1-nearest-neighbour (the nearest training
impact in standardised features, its outcome), the training mean (its outputs' mean) and the training
distribution (all training outcomes as the ensemble), and the floor — the DEM's own scatter: the other seeds
of the same point as the ensemble (leave-one-seed-out; an overestimate of the floor with few seeds) or,
when a `truth` sampler is given (synthetic database), samples of the true distribution.
"""
from __future__ import annotations

import json
import time
from pathlib import Path
from typing import Callable

import matplotlib
import numpy as np
from scipy.spatial import cKDTree

from rockfrag.files import write_text_atomic
from rockfrag.version import code_version

from .dataset import Dataset
from .distribution import covered, crps_ensemble, model_features, randomised_coverage
from .model import FragmentationModel
from .schema import FRAGMENTED_THRESHOLD, N_LARGEST

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402  (after choosing the Agg backend)

OUTPUT_NAMES = (["n_fragments", "m1", "m2", "m3"] +
                [f"v{i}{c}" for i in (1, 2, 3) for c in "xyz"])
Sampler = Callable[[np.ndarray, int], np.ndarray]          # (points (p, d), S) → (S, p, 13)


def outputs13(n_fragments: np.ndarray, fractions: np.ndarray, v_local: np.ndarray) -> np.ndarray:
    """(..., 13): count, m1..m3, v1x..v3z."""
    lead = fractions.shape[:-1]
    return np.concatenate([np.asarray(n_fragments, float)[..., None], fractions[..., :3],
                           v_local[..., :3, :].reshape(lead + (9,))], axis=-1)


def group_points(X: np.ndarray) -> tuple[np.ndarray, list[np.ndarray]]:
    """(unique inputs (p, d), row indices of each) of held-out impacts; equal inputs = one point."""
    keys = [tuple(np.round(x, 9)) for x in np.asarray(X, float)]
    first: dict[tuple, list[int]] = {}
    for i, k in enumerate(keys):
        first.setdefault(k, []).append(i)
    rows = [np.array(v) for v in first.values()]
    return np.asarray(X, float)[[r[0] for r in rows]], rows


def point_inputs(Xp: np.ndarray, rows: list[np.ndarray], test: Dataset, model: FragmentationModel
                 ) -> np.ndarray:
    """The model's inputs at each held-out point: its 7 inputs, plus the point's K_s/K_n when the model has it."""
    if len(model.inputs) == Xp.shape[1]:
        return Xp
    return np.column_stack([Xp, [np.median(test.ks_kn[r]) for r in rows]])


def forecast_model(model: FragmentationModel, X: np.ndarray, n_samples: int, seed: int
                   ) -> tuple[np.ndarray, np.ndarray | None, dict]:
    """(median (p, 13), samples (S, p, 13) or None for a point method, extras) of a model at points X."""
    med = model.predict_local(X, clamp=True)
    median = outputs13(med.n_fragments, med.fractions, med.v_local)
    extras = {"fragmented": med.fragmented}
    if not model.distributional:
        return median, None, extras
    rng = np.random.default_rng(seed)
    t0 = time.process_time()
    s = model.predict_local(np.tile(X, (n_samples, 1)), clamp=True, rng=rng)
    extras["cpu_s_per_sample"] = (time.process_time() - t0) / (n_samples * len(X))
    samples = outputs13(s.n_fragments, s.fractions, s.v_local).reshape(n_samples, len(X), 13)
    frag = s.fractions[:, 0].reshape(n_samples, len(X)) < model.metadata["fragmented_threshold"]
    extras["fragmented"] = frag.mean(axis=0) > 0.5
    extras["violations"] = consistency_violations(s.n_fragments, s.fractions, s.v_local, np.tile(X[:, 5], n_samples))
    return median, samples, extras


def consistency_violations(n: np.ndarray, f: np.ndarray, v: np.ndarray, speed: np.ndarray) -> dict:
    """Counts of samples breaking the rules of item 2 (each should be 0)."""
    listed = np.arange(N_LARGEST)[None, :] < np.minimum(n, N_LARGEST)[:, None]
    energy = (f[:, :, None] * v ** 2).sum(axis=(1, 2)) / speed ** 2
    return {"n_samples": int(len(n)),
            "unsorted": int((np.diff(f, axis=1) > 1e-15).any(axis=1).sum()),
            "sum_above_1": int((f.sum(axis=1) > 1 + 1e-12).sum()),
            "negative": int((f < 0).any(axis=1).sum()),
            "energy_above_impact": int((energy > 1 + 1e-9).sum()),
            "nonzero_beyond_count": int(((f != 0) & ~listed).any(axis=1).sum()
                                        + ((v != 0) & ~listed[:, :, None]).any(axis=(1, 2)).sum()),
            "count_below_1": int((n < 1).sum())}


def _against(ens: np.ndarray, y: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(CRPS, covered, randomised coverage) of the outcomes y (seeds, 13) under one point's ensemble (13, S)."""
    members = np.broadcast_to(ens, (len(y),) + ens.shape)
    lo, hi = np.quantile(ens, [0.1, 0.9], axis=1)
    return crps_ensemble(members, y), covered(y, lo, hi), randomised_coverage(members, y)


def _seed_deviations(y: np.ndarray) -> np.ndarray:
    """|y - median(y)| of one point's (seeds, 13) outcomes: the terms of the DEM's seed MAD."""
    return np.abs(y - np.median(y, axis=0))


def _point_terms(median: np.ndarray, samples: np.ndarray | None, Y: list[np.ndarray]) -> dict[str, np.ndarray]:
    """Per point p (Y[p]: its (seeds, 13) outcomes), the sums over its seeds of each metric's terms (p, 13) and
    its number of seeds `n` (p,): every metric is a sum over chosen points over their seeds."""
    terms = {k: np.zeros((len(Y), 13)) for k in ("crps", "err", "cover", "pit", "mad")}
    for p, y in enumerate(Y):
        terms["err"][p] = np.abs(median[p] - y).sum(axis=0)
        terms["mad"][p] = _seed_deviations(y).sum(axis=0)
        if samples is None:
            terms["crps"][p], terms["cover"][p], terms["pit"][p] = terms["err"][p], np.nan, np.nan
            continue
        for key, value in zip(("crps", "cover", "pit"), _against(samples[:, p, :].T, y)):
            terms[key][p] = value.sum(axis=0)
    terms["n"] = np.array([len(y) for y in Y], dtype=float)
    return terms


def _metrics(t: dict[str, np.ndarray], points: np.ndarray | slice = slice(None)) -> dict[str, np.ndarray]:
    """The metrics over the given points (an index array (..., p) of draws, or all); sums taken over the
    points' axis, so each point weighs by its seeds."""
    crps, err, cover, pit, mad = (t[key][points].sum(axis=-2) for key in ("crps", "err", "cover", "pit", "mad"))
    n = t["n"][points].sum(axis=-1)[..., None]
    return {"crps": crps / n, "median_mae": err / n, "coverage_10_90": cover / n,
            "coverage_10_90_randomised": pit / n, "median_mae_over_seed_mad": err / np.where(mad > 0, mad, np.nan)}


def _score(median: np.ndarray, samples: np.ndarray | None, Y: list[np.ndarray]) -> dict:
    """Per-output metrics of one method; Y[p] is (seeds, 13) of point p."""
    m = _metrics(_point_terms(median, samples, Y))
    return {k: m[k] for k in ("crps", "median_mae", "coverage_10_90", "coverage_10_90_randomised")}


BOOTSTRAP_DRAWS = 4000


def bootstrap(median: np.ndarray, samples: np.ndarray, Y: list[np.ndarray], draws: int = BOOTSTRAP_DRAWS,
              seed: int = 0) -> dict:
    """How sure the held-out figures are: the points (independent draws of the input box; a point's seeds share
    its inputs) resampled with replacement `draws` times, each metric recomputed. Per output its 5 % and 95 %
    quantiles and the share of draws meeting its target; the share meeting it on all 13 outputs; and,
    for comparison, the share of such held-out sets on which a calibrated forecast would meet the coverage band
    on all 13 (each outcome inside its 10-90 % interval with probability 0.8, independently; outputs taken as
    independent)."""
    t = _point_terms(median, samples, Y)
    rng = np.random.default_rng(seed)
    m = _metrics(t, rng.integers(len(Y), size=(draws, len(Y))))
    meets = {"median_mae_over_seed_mad": m["median_mae_over_seed_mad"] <= 1.5,
             "coverage_10_90": _in_band(m["coverage_10_90"]),
             "coverage_10_90_randomised": _in_band(m["coverage_10_90_randomised"])}
    outcomes = int(t["n"].sum())
    calibrated = _in_band(rng.binomial(outcomes, 0.8, size=(draws, 13)) / outcomes)
    out = {"draws": draws, "quantiles": [0.05, 0.95]}
    for k, v in meets.items():
        low, high = np.nanquantile(m[k], [0.05, 0.95], axis=0)
        out[k] = {"low": low.tolist(), "high": high.tolist(), "share_meeting_target": v.mean(axis=0).tolist(),
                  "share_meeting_target_on_all": float(v.all(axis=1).mean())}
    out["calibrated_share_coverage_on_all"] = float(calibrated.all(axis=1).mean())
    return out


def _in_band(coverage: np.ndarray) -> np.ndarray:
    return (coverage >= 0.75 - 1e-9) & (coverage <= 0.85 + 1e-9)   # the target band 75-85 % (170 of 200 is inside)


def seed_floor(Y: list[np.ndarray], truth: np.ndarray | None) -> dict:
    """The DEM's own scatter: seed MAD about the seeds' median, and the floor CRPS and median error (truth
    samples when known, else leave-one-seed-out: the other seeds as the ensemble, their median as the median).

    The seed MAD is taken about each point's median of all its seeds, which sits nearer them than any
    prediction made without them can: with 5 seeds the DEM's own median of the other four scores 1.31-1.43
    times it on database v2's held-out set (docs/decisions.md D-047), so that ratio, not 1, is
    the floor of the target's median error / seed MAD."""
    mad = np.concatenate([_seed_deviations(y) for y in Y]).mean(axis=0)
    if max(len(y) for y in Y) < 2:
        mad = np.full(Y[0].shape[1], np.nan)             # one seed per point: the scatter is unknown
    crps, cover, pit, err = [], [], [], []
    for p, y in enumerate(Y):
        if truth is not None:
            for acc, value in zip((crps, cover, pit), _against(truth[:, p, :].T, y)):
                acc.append(value)
            err.append(np.abs(y - np.median(truth[:, p, :], axis=0)))
        elif len(y) > 1:
            for s in range(len(y)):
                others = np.delete(y, s, axis=0)
                crps.append(crps_ensemble(others.T, y[s])[None, :])
                err.append(np.abs(y[s] - np.median(others, axis=0))[None, :])
    out = {"seed_mad": mad,
           "median_mae": np.concatenate(err).mean(axis=0) if err else np.full(13, np.nan),
           "crps": np.concatenate(crps).mean(axis=0) if crps else np.full(13, np.nan),
           "coverage_10_90": np.concatenate(cover).mean(axis=0) if cover else np.full(13, np.nan),
           "coverage_10_90_randomised": np.concatenate(pit).mean(axis=0) if pit else np.full(13, np.nan)}
    return out


def evaluate_heldout(models: dict[str, FragmentationModel], train: Dataset, test: Dataset,
                     n_samples: int = 200, seed: int = 0, truth: Sampler | None = None,
                     threshold: float = FRAGMENTED_THRESHOLD) -> dict:
    """All rows of the module doc on the held-out set `test`; JSON-ready."""
    Xp, rows = group_points(test.X)
    Yall = outputs13(test.n_fragments, test.fractions, test.v_local)
    Y = [Yall[r] for r in rows]
    frag_dem = np.array([(test.fractions[r, 0] < threshold).mean() > 0.5 for r in rows])
    res: dict = {"n_points": len(rows), "n_impacts": int(len(test.X)),
                 "seeds_per_point": sorted({len(r) for r in rows}), "outputs": OUTPUT_NAMES,
                 "n_samples": n_samples, "methods": {}}
    for name, model in models.items():
        median, samples, extras = forecast_model(model, point_inputs(Xp, rows, test, model), n_samples, seed)
        row = {k: v.tolist() for k, v in _score(median, samples, Y).items()}
        row["stage1_accuracy"] = float((extras["fragmented"] == frag_dem).mean())
        row["kind"] = "distribution" if samples is not None else "point"
        if samples is not None and max(len(r) for r in rows) > 1:
            row["bootstrap"] = bootstrap(median, samples, Y, seed=seed)
        row["description"] = model.metadata["description"]
        for k in ("violations", "cpu_s_per_sample"):
            if k in extras:
                row[k] = extras[k]
        res["methods"][name] = row
    # baselines from the training data
    Ytr = outputs13(train.n_fragments, train.fractions, train.v_local)
    Ftr, Fte = model_features(train.X), model_features(Xp)
    mu, sd = Ftr.mean(axis=0), np.where(Ftr.std(axis=0) > 0, Ftr.std(axis=0), 1.0)
    _, nn1 = cKDTree((Ftr - mu) / sd).query((Fte - mu) / sd)
    frag_tr = train.fractions[:, 0] < threshold
    baselines = {"1-nearest-neighbour": (Ytr[nn1], None, frag_tr[nn1]),
                 "training mean": (np.broadcast_to(Ytr.mean(axis=0), (len(Xp), 13)), None,
                                   np.full(len(Xp), frag_tr.mean() > 0.5)),
                 "training distribution": (np.broadcast_to(np.median(Ytr, axis=0), (len(Xp), 13)),
                                           np.broadcast_to(Ytr[:, None, :], (len(Ytr), len(Xp), 13)),
                                           np.full(len(Xp), frag_tr.mean() > 0.5))}
    for name, (median, samples, frag) in baselines.items():
        row = {k: v.tolist() for k, v in _score(median, samples, Y).items()}
        row["stage1_accuracy"] = float((frag == frag_dem).mean())
        row["kind"] = "distribution" if samples is not None else "point"
        res["methods"][name] = row
    floor = seed_floor(Y, truth(Xp, max(n_samples, 400)) if truth is not None else None)
    res["floor"] = {k: v.tolist() for k, v in floor.items()}
    res["floor"]["kind"] = "truth samples" if truth is not None else (
        "leave-one-seed-out" if max(len(r) for r in rows) > 1 else "unavailable (one seed per point)")
    mad = floor["seed_mad"]
    for row in list(res["methods"].values()) + [res["floor"]]:
        ratio = np.asarray(row["median_mae"]) / np.where(mad > 0, mad, np.nan)
        row["median_mae_over_seed_mad"] = ratio.tolist()
    return res


def targets(res: dict, name: str = "resample") -> dict:
    """The module's targets for method `name`, each True/False (None where it cannot be judged)."""
    m = res["methods"].get(name)
    if m is None:
        return {}
    crps = np.asarray(m["crps"])
    ratio = np.asarray(m["median_mae_over_seed_mad"], dtype=float)
    cover = np.asarray(m["coverage_10_90"])
    pit = np.asarray(m.get("coverage_10_90_randomised", np.full(len(cover), np.nan)), dtype=float)
    nn1, mean = (np.asarray(res["methods"][k]["crps"]) for k in ("1-nearest-neighbour", "training mean"))
    v = m.get("violations", {})
    return {"stage1_accuracy_ge_0.95": m["stage1_accuracy"] >= 0.95,
            "median_mae_le_1.5_seed_mad": None if not np.isfinite(ratio).all() else bool((ratio <= 1.5).all()),
            "crps_better_than_1nn_and_mean": bool(((crps < nn1) & (crps < mean)).all()),
            "coverage_75_85": None if not np.isfinite(cover).all() else bool(((cover >= 0.75) & (cover <= 0.85)).all()),
            "randomised_coverage_75_85": None if not np.isfinite(pit).all() else
            bool(((pit >= 0.75) & (pit <= 0.85)).all()),
            "no_consistency_violation": (sum(val for k, val in v.items() if k != "n_samples") == 0) if v else None}


def _f(x: float, digits: int = 3) -> str:
    return "—" if x is None or not np.isfinite(x) else f"{x:.{digits}g}"


def markdown(res: dict, title: str) -> str:
    names = list(res["methods"])
    out = [f"# {title}", "",
           f"{res['n_points']} held-out points, {res['n_impacts']} impacts (seeds per point: "
           f"{res['seeds_per_point']}); {res['n_samples']} samples per point for the distributions. "
           f"Floor: {res['floor']['kind']}.", ""]
    for key, label in (("crps", "CRPS (lower is better; the floor is the DEM's own scatter)"),
                       ("coverage_10_90", "coverage of the 10-90 % interval (ideal 0.80)"),
                       ("coverage_10_90_randomised", "randomised coverage of the 10-90 % interval (ideal 0.80 "
                        "also where outcomes sit on an atom of the forecast)"),
                       ("median_mae", "mean absolute error of the median prediction (floor: the median of the "
                        "other seeds, or the true median; seed MAD: the seeds about their own median, the target's "
                        "unit)"),
                       ("median_mae_over_seed_mad", "median error / DEM seed MAD (target ≤ 1.5; the floor is above "
                        "1: the seed MAD is taken about a median of the very seeds it measures)")):
        mad_column = key == "median_mae"
        out += [f"## {label}", "", "| output | " + " | ".join(names) + " | floor |" + (" seed MAD |" if mad_column
                                                                                     else ""),
                "|---|" + "---|" * (len(names) + 1 + mad_column)]
        floor = res["floor"].get(key)
        for j, o in enumerate(res["outputs"]):
            vals = [res["methods"][n][key][j] for n in names]
            fl = floor[j] if floor is not None else np.nan
            out.append(f"| {o} | " + " | ".join(_f(v) for v in vals) + f" | {_f(fl)} |" +
                       (f" {_f(res['floor']['seed_mad'][j])} |" if mad_column else ""))
        out.append("")
    for n in names:
        b = res["methods"][n].get("bootstrap")
        if b:
            out += _bootstrap_table(n, b, res)
    out += ["## stage 1 (heavily fragmented by the majority of the seeds)", "",
            "| method | accuracy |", "|---|---|"]
    out += [f"| {n} | {_f(res['methods'][n]['stage1_accuracy'])} |" for n in names]
    for n in names:
        v = res["methods"][n].get("violations")
        if v:
            out += ["", f"Consistency of {n}'s {v['n_samples']} samples (counts breaking each rule): " +
                    ", ".join(f"{k} {val}" for k, val in v.items() if k != "n_samples")]
        if "cpu_s_per_sample" in res["methods"][n]:
            out.append(f"{n}: {res['methods'][n]['cpu_s_per_sample'] * 1e6:.2f} CPU µs per impact and sample "
                       f"(batch of {res['n_points'] * res['n_samples']})")
    return "\n".join(out) + "\n"


def _bootstrap_table(name: str, b: dict, res: dict) -> list[str]:
    keys = ("median_mae_over_seed_mad", "coverage_10_90", "coverage_10_90_randomised")
    m = res["methods"][name]
    lines = [f"## {name}: how sure these figures are (the {res['n_points']} points resampled {b['draws']} times; "
             "value [5-95 %], share of the draws meeting the target)", "",
             "| output | median error / seed MAD (≤ 1.5) | coverage (0.75-0.85) | randomised coverage (0.75-0.85) |",
             "|---|---|---|---|"]
    for j, o in enumerate(res["outputs"]):
        lines.append(f"| {o} | " + " | ".join(
            f"{_f(m[k][j])} [{_f(b[k]['low'][j])}–{_f(b[k]['high'][j])}] {b[k]['share_meeting_target'][j]:.0%}"
            for k in keys) + " |")
    on_all = ", ".join(f"{k} {b[k]['share_meeting_target_on_all']:.0%}" for k in keys)
    lines += ["", f"Share of the draws meeting the target on all 13 outputs: {on_all}; a calibrated forecast would "
              f"meet the coverage band on all 13 in {b['calibrated_share_coverage_on_all']:.0%} of such held-out sets.",
              ""]
    return lines


def plot(res: dict, test: Dataset, models: dict[str, FragmentationModel], path: Path, seed: int = 0) -> None:
    """Left: CRPS over the floor per output and method. Right: the 10-90 % intervals of the distributional
    model at each held-out point beside the DEM's seed outcomes (m1 and v1z)."""
    names = list(res["methods"])
    floor = np.asarray(res["floor"]["crps"], float)
    fig, axes = plt.subplots(1, 3, figsize=(17, 4.8))
    x = np.arange(len(res["outputs"]))
    width = 0.8 / len(names)
    norm = np.where(np.isfinite(floor) & (floor > 0), floor, np.nan)
    if not np.isfinite(norm).any():
        norm = np.asarray(res["methods"]["training mean"]["crps"], float)
    for i, n in enumerate(names):
        axes[0].bar(x + i * width, np.asarray(res["methods"][n]["crps"]) / norm, width, label=n)
    axes[0].axhline(1.0, color="k", lw=0.8)
    axes[0].set_xticks(x + 0.4 - width / 2, res["outputs"], rotation=60, fontsize=8)
    axes[0].set_yscale("log")
    axes[0].set_ylabel("CRPS / floor" if np.isfinite(floor).any() else "CRPS / training mean's")
    axes[0].legend(fontsize=7)
    dist = [n for n in models if models[n].distributional]
    Xp, rows = group_points(test.X)
    for ax, j in zip(axes[1:], (1, 6)):
        y = outputs13(test.n_fragments, test.fractions, test.v_local)
        order = np.argsort([np.median(y[r, j]) for r in rows])
        for rank, p in enumerate(order):
            ax.plot(np.full(len(rows[p]), rank), y[rows[p], j], "k.", ms=3)
        if dist:
            m = models[dist[0]]
            _, samples, _ = forecast_model(m, point_inputs(Xp, rows, test, m), 200, seed)
            lo, med, hi = np.quantile(samples[:, order, j], [0.1, 0.5, 0.9], axis=0)
            ax.fill_between(np.arange(len(order)), lo, hi, alpha=0.3, step="mid", label=f"{dist[0]} 10-90 %")
            ax.plot(np.arange(len(order)), med, "-", lw=0.8, label=f"{dist[0]} median")
            ax.legend(fontsize=7)
        ax.set_xlabel("held-out point (sorted by the DEM seeds' median)")
        ax.set_ylabel(res["outputs"][j] + (" (m/s, local)" if j >= 4 else " (fraction of block)"))
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def write_evaluation(res: dict, out: Path, title: str, notes: list[str], extra_md: str = "") -> None:
    """evaluation.md and evaluation.json in `out` (the plot is written by `plot`), naming the code version that
    evaluated (a model reused from an earlier version keeps its own in its metadata)."""
    res = {**res, "targets": targets(res), "notes": notes, "evaluated_by_code_version": code_version()}
    write_text_atomic(out / "evaluation.json", json.dumps(res, indent=1, default=str, ensure_ascii=False) + "\n")
    text = markdown(res, title) + f"\nEvaluated by code version {res['evaluated_by_code_version']}.\n"
    text += "\n## targets (resample)\n\n" + "\n".join(
        f"- {k}: {'n/a' if v is None else ('holds' if v else 'FAILS')}" for k, v in res["targets"].items())
    text += "\n\n" + "\n".join(f"- NOTE: {n}" for n in notes) + "\n" + extra_md
    write_text_atomic(out / "evaluation.md", text)
