"""Overview plots of a store: what broke, how much, and what it cost (matplotlib, Agg)."""
from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from .store import open_store, read_frame  # noqa: E402


def plot_store(path: str | Path, out_dir: str | Path) -> list[Path]:
    """Write overview.png (fragments and largest-fragment mass share against the normal impact speed
    V sin θ, coloured by ground modulus; wall time per impact) into out_dir; return the files."""
    path, out_dir = Path(path), Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    df = read_frame(path)
    with open_store(path) as f:
        wall = f["timing/runner_wall_time_s"][()]
    ok = df[df.status == "ok"]
    vn = ok.velocity * np.sin(np.radians(ok.incidence_deg))
    fig, ax = plt.subplots(1, 3, figsize=(15, 4.5))
    sc = ax[0].scatter(vn, ok.n_fragments.to_numpy(float), c=np.log10(ok.ground_young), s=12, cmap="viridis")
    ax[0].set(xlabel="normal impact speed V sin θ (m/s)", ylabel="fragments", yscale="symlog")
    fig.colorbar(sc, ax=ax[0], label="log10 ground E (Pa)")
    sc = ax[1].scatter(vn, ok.mass_1 / ok.block_mass, c=np.log10(ok.tensile), s=12, cmap="plasma")
    fig.colorbar(sc, ax=ax[1], label="log10 tensile strength T (Pa)")
    ax[1].set(xlabel="normal impact speed V sin θ (m/s)", ylabel="largest fragment / block mass", ylim=(0, 1.05))
    fin = wall[np.isfinite(wall)]
    ax[2].hist(fin, bins=30)
    ax[2].set(xlabel="wall time per impact (s)", ylabel="impacts",
              title=f"{len(ok)} ok, {len(df) - len(ok)} failed; median {np.median(fin) if fin.size else 0:.1f} s")
    fig.suptitle(f"{path.name}")
    fig.tight_layout()
    target = out_dir / "overview.png"
    fig.savefig(target, dpi=110)
    plt.close(fig)
    return [target]
