"""Plots of one impact: energy history (Eqs. 4-4…4-8) and the fragments."""
from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402


def plot_impact(result: dict, outdir: str) -> list[str]:
    """Write energy.png and fragments.png into outdir; returns their paths."""
    out = Path(outdir)
    out.mkdir(parents=True, exist_ok=True)
    e = result["energy"]
    t = np.array(e["time"]) * 1e3
    e0 = e["initial"]
    fig, ax = plt.subplots(figsize=(7, 4))
    parts = ["kinetic", "strain", "friction", "damping", "cracking"]
    ax.stackplot(t, *[np.array(e[k]) / e0 for k in parts], labels=[
        "kinetic E_K", "strain E_S", "friction E_F", "ground damping E_D", "cracking E_C"], alpha=0.8)
    ax.plot(t, np.array(e["total"]) / e0, "k-", lw=1.5, label="total E_T")
    ax.set_xlabel("time (ms)")
    ax.set_ylabel("energy / initial kinetic energy")
    ax.set_title(f"balance error {100 * result['balance_error']:.2f} %")
    ax.legend(loc="lower right", fontsize=8)
    fig.tight_layout()
    p1 = out / "energy.png"
    fig.savefig(p1, dpi=120)
    plt.close(fig)

    fr = result["fragments"]
    m = np.array([f["mass"] for f in fr])
    v = np.array([f["velocity"] for f in fr]).reshape(-1, 3)
    fig, (a1, a2) = plt.subplots(1, 2, figsize=(10, 4))
    a1.loglog(np.arange(1, len(m) + 1), m / result["block_mass"], "o-", ms=3)
    a1.set_xlabel("fragment rank")
    a1.set_ylabel("mass / block mass")
    a1.set_title(f"{result['n_fragments']} fragments")
    sc = a2.scatter(v[:, 0], v[:, 2], s=10 + 300 * m / m.max(), c=np.log10(m), cmap="viridis")
    a2.set_xlabel("V_x local (m/s)")
    a2.set_ylabel("V_z local, normal (m/s)")
    fig.colorbar(sc, ax=a2, label="log10 mass (kg)")
    fig.tight_layout()
    p2 = out / "fragments.png"
    fig.savefig(p2, dpi=120)
    plt.close(fig)
    return [str(p1), str(p2)]
