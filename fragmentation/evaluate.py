"""Evaluation on a separate off-grid test set (§5.3.5, §5.4.2): metrics table, parity plots, JSON.

Quantities (the reference's Figs. 5-6…5-8 and 5-11…5-13): stage-1 accuracy (heavily fragmented or not, all
test impacts); fragment count (R², MAE; all impacts; the method's count estimate, also for intact blocks);
largest-fragment mass fraction m_1/M (R², MAE; all impacts; an intact prediction is 1); largest-fragment
local V_z (R², MAE; on the impacts both the DEM and the method call heavily fragmented — elsewhere the
module returns the caller's rebound, not a prediction).
"""
from __future__ import annotations

import json
from pathlib import Path

import matplotlib
import numpy as np

from .dataset import Dataset
from .model import FragmentationModel

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402  (after choosing the Agg backend)

METRICS = [("stage1_accuracy", "stage-1 accuracy", True), ("count_r2", "fragment count R²", True),
           ("count_mae", "fragment count MAE", False), ("m1_r2", "largest mass fraction R²", True),
           ("m1_mae", "largest mass fraction MAE", False), ("vz1_r2", "largest V_z R²", True),
           ("vz1_mae", "largest V_z MAE (m/s)", False)]


def r2(y: np.ndarray, p: np.ndarray) -> float:
    ss = float(((y - y.mean()) ** 2).sum())
    return float(1.0 - ((y - p) ** 2).sum() / ss) if len(y) > 1 and ss > 0 else float("nan")


def evaluate(model: FragmentationModel, test: Dataset) -> tuple[dict, dict]:
    """(metrics, paired arrays for the plots) of one model on a test set (inputs clamped if outside)."""
    pred = model.predict_local(test.inputs_for(len(model.inputs)), clamp=True)
    frag_dem = test.fragmented(model.metadata["fragmented_threshold"])
    both = frag_dem & pred.fragmented
    pairs = {"count": (test.n_fragments, pred.n_fragments.astype(float)),
             "m1": (test.fractions[:, 0], pred.fractions[:, 0]),
             "vz1": (test.v_local[both, 0, 2], pred.v_local[both, 0, 2])}
    m = {"n_test": len(test.X), "n_fragmented_dem": int(frag_dem.sum()),
         "n_fragmented_pred": int(pred.fragmented.sum()), "n_vz1": int(both.sum()),
         "n_clamped": int(pred.clamped.sum()),
         "stage1_accuracy": float((pred.fragmented == frag_dem).mean())}
    for key, (y, p) in pairs.items():
        m[f"{key}_r2"], m[f"{key}_mae"] = r2(y, p), float(np.abs(y - p).mean()) if len(y) else float("nan")
    return m, pairs


def parity_plot(pairs: dict[str, dict], path: Path) -> None:
    """Figs. 5-6…5-8 (nn) and 5-11…5-13 (interp): predicted against DEM, one column per method."""
    names = list(pairs)
    labels = {"count": "number of fragments", "m1": "largest fragment mass / block mass",
              "vz1": "largest fragment V_z (m/s)"}
    fig, axes = plt.subplots(3, len(names), figsize=(4.2 * len(names), 11), squeeze=False)
    for c, name in enumerate(names):
        for r, key in enumerate(labels):
            ax = axes[r, c]
            y, p = pairs[name][key]
            ax.scatter(y, p, s=14, alpha=0.7)
            both = np.concatenate([y, p]) if len(y) else np.array([0.0, 1.0])
            lim = [both.min(), both.max()]
            ax.plot(lim, lim, "k--", lw=0.8)
            ax.set_xlabel(f"database (test set): {labels[key]}")
            ax.set_ylabel(f"{name}: {labels[key]}")
            ax.set_title(f"{name}, {key} (n = {len(y)})", fontsize=9)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def _fmt(x: float) -> str:
    return "—" if x is None or not np.isfinite(x) else f"{x:.3g}"


def markdown_table(results: dict[str, dict]) -> str:
    names = list(results)
    lines = ["| quantity | " + " | ".join(names) + (" | better |" if len(names) > 1 else " |"),
             "|---|" + "---|" * (len(names) + (len(names) > 1))]
    for key, label, higher in METRICS:
        vals = [results[n][key] for n in names]
        row = f"| {label} | " + " | ".join(_fmt(v) for v in vals) + " |"
        if len(names) > 1:
            finite = [(v, n) for v, n in zip(vals, names) if np.isfinite(v)]
            best = (max if higher else min)(finite)[1] if finite else "—"
            row += f" {best} |"
        lines.append(row)
    for key, label in (("n_test", "test impacts"), ("n_fragmented_dem", "heavily fragmented (DEM)"),
                       ("n_fragmented_pred", "heavily fragmented (predicted)"), ("n_vz1", "impacts in V_z rows"),
                       ("n_clamped", "test impacts clamped to the training ranges")):
        lines.append(f"| {label} | " + " | ".join(str(results[n][key]) for n in names) +
                     (" | |" if len(names) > 1 else " |"))
    return "\n".join(lines)


def write_report(models: dict[str, FragmentationModel], test: Dataset, out: Path, notes: list[str]) -> dict:
    """evaluation.md, evaluation.json and parity.png in `out`; returns the JSON content."""
    results, pairs = {}, {}
    for name, model in models.items():
        results[name], pairs[name] = evaluate(model, test)
    if models:
        parity_plot(pairs, out / "parity.png")
    md = next(iter(models.values())).metadata if models else {}
    report = {"results": results, "notes": notes, "test_content_sha256": test.content_sha256,
              "models": {n: {"description": m.metadata["description"], "selection": m.metadata["selection"],
                             "database": m.metadata["database"]} for n, m in models.items()},
              "code_version": md.get("code_version"), "packages": md.get("packages")}
    (out / "evaluation.json").write_text(json.dumps(report, indent=2, default=str, ensure_ascii=False) + "\n")
    text = ["# Fragmentation module: evaluation on the off-grid test set", "",
            markdown_table(results) if results else "(no model trained)", "",
            "Metric definitions: see fragmentation/evaluate.py. Parity plots: parity.png.", ""]
    text += [f"- {m.method}: {m.metadata['description']}" for m in models.values()]
    if "nn" in models:
        sel = models["nn"].metadata["selection"]
        text += ["", "Hidden sizes by cross-validation (one-standard-error rule) beside the reference's:", "",
                 "| network | chosen | reference | CV scores (hidden: mean ± std) |", "|---|---|---|---|"]
        for key in ("stage1_fragmented", "stage1_count", "stage2"):
            cv = sel[key]["cv"] or []
            scores = ", ".join(f"{c['hidden']}: {c['mean_score']:.4f} ± {c['std_score']:.4f}" for c in cv)
            text.append(f"| {key} | {sel[key]['hidden']} | {sel['reference_hidden'][key]} | {scores or 'fixed'} |")
    text += ["", *[f"- NOTE: {n}" for n in notes], "",
             f"Code version {md.get('code_version')}; packages {md.get('packages')}."]
    (out / "evaluation.md").write_text("\n".join(text) + "\n")
    return report
