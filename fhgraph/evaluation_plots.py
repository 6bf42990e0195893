"""Pictures of a sequence evaluation (matplotlib, imported lazily; ``pip install fhgraph[plot]``)."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from .evaluation import LEGEND, METHODS
from .plotting import plane_style

__all__ = ["plot_evaluation"]

_COLORS = {"CALI": "k", "SIMU": "tab:red", "LM": "tab:blue", "NORM": "tab:green", "RELIEF": "tab:orange",
           "LINKED": "tab:purple"}
_SHORT = {"CALI": "calibrated cameras (reference)", "SIMU": "joint F + H (method='joint')",
          "LM": "F alone, Sampson LM (method='separate')", "NORM": "8-point, closed form (method='linear')",
          "LINKED": "all pairs in one graph"}


def _label(m: str) -> str:
    """Legend text: the name and what it is."""
    return f"{m}: {_SHORT.get(m, LEGEND.get(m, m))}"


def _plt():
    try:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
    except ImportError as exc:  # pragma: no cover - depends on the environment
        raise ImportError("plotting needs matplotlib: pip install 'fhgraph[plot]'") from exc
    return plt


def _epipole(F):
    U = np.linalg.svd(np.asarray(F))[0]
    e = U[:, 2]
    return e[:2] / e[2]


def plot_evaluation(doc: dict, seq, pair, outdir) -> list[Path]:
    """Write three PNGs to ``outdir``: epipoles (Fig. 4 style), the frame with planes and epipolar
    lines, and the distance to CALI per pair. Returns their paths."""
    plt = _plt()
    outdir = Path(outdir)
    outdir.mkdir(parents=True, exist_ok=True)
    paths = []
    rec = next((r for r in doc["pairs"] if tuple(r["views"]) == tuple(pair)), None)
    if rec is not None:
        i, j = rec["views"]
        # 1. epipoles of every method around CALI, with two epipolar lines each (Fig. 4)
        fig, ax = plt.subplots(figsize=(6, 5))
        ec = _epipole(rec["F"]["CALI"])
        x1, _, _ = seq.pair(i, j)
        pts = x1[[0, len(x1) // 2]]
        span = max(5.0, max(np.abs(_epipole(rec["F"][m]) - ec).max() for m in METHODS) * 1.5)
        for m in ("CALI", *METHODS):
            F = np.asarray(rec["F"][m])
            e = _epipole(F)
            ax.plot(*e, "o" if m == "CALI" else "x", color=_COLORS[m], ms=9, mew=2, ls="none",
                    label=f"{_label(m)}, epipole and 2 epipolar lines")
            for p in pts:
                l = F @ np.append(p, 1.0)
                xs = np.linspace(ec[0] - span, ec[0] + span, 50)
                if abs(l[1]) > 1e-12:
                    ax.plot(xs, -(l[0] * xs + l[2]) / l[1], "-", color=_COLORS[m], lw=0.8, alpha=0.7)
        ax.set_xlim(ec[0] - span, ec[0] + span)
        ax.set_ylim(ec[1] + span, ec[1] - span)
        ax.set_title(f"epipoles in view {j} (pair {i}-{j}) around the calibrated one")
        ax.set_xlabel(f"x [px] in view {j}")
        ax.set_ylabel(f"y [px] in view {j}")
        ax.tick_params(labelsize=9)
        ax.grid(alpha=0.3)
        ax.legend(loc="upper center", bbox_to_anchor=(0.5, -0.13), fontsize=8, ncol=1)
        p = outdir / f"epipoles_{i}_{j}.png"
        fig.savefig(p, dpi=120, bbox_inches="tight")
        plt.close(fig)
        paths.append(p)
        # 2. the frame of view j, points coloured by plane, SIMU epipolar lines
        fig, ax = plt.subplots(figsize=(6, 6))
        try:
            ax.imshow(seq.image(j), cmap="gray")
        except (FileNotFoundError, ValueError):
            W, H = doc["image_size"]
            ax.set_xlim(0, W)
            ax.set_ylim(H, 0)
        _, x2, _ = seq.pair(i, j)
        labels = np.asarray(rec["labels"])
        off = labels < 0
        ax.plot(*x2[off].T, "o", mfc="w", mec="k", mew=0.6, ms=3.5, ls="none", label=f"on no plane ({int(off.sum())})")
        for n, k in enumerate(np.unique(labels[labels >= 0])):
            col, mk = plane_style(n)
            sel = labels == k
            ax.plot(*x2[sel].T, mk, color=col, mec="k", mew=0.4, ms=5, ls="none", label=f"plane {k} ({int(sel.sum())})")
        F = np.asarray(rec["F"]["SIMU"])
        W, H = doc["image_size"]
        for p1 in x1[:: max(1, len(x1) // 12)]:
            l = F @ np.append(p1, 1.0)
            if abs(l[1]) > 1e-12:
                xs = np.array([0.0, W])
                ax.plot(xs, -(l[0] * xs + l[2]) / l[1], "-", color="yellow", lw=0.6)
        ax.set_xlim(0, W)
        ax.set_ylim(H, 0)
        ax.plot([], [], "-", color="yellow", lw=0.8, label="epipolar lines of SIMU's F")
        ax.set_title(f"view {j} (pair {i}-{j}): points by plane, SIMU's epipolar lines")
        ax.set_xlabel(f"x [px] in view {j}")
        ax.set_ylabel(f"y [px] in view {j}")
        ax.tick_params(labelsize=9)
        n_entries = len(ax.get_legend_handles_labels()[0])
        ax.legend(loc="upper center", bbox_to_anchor=(0.5, -0.1), fontsize=8, ncol=min(4, n_entries))
        p = outdir / f"frame_{i}_{j}.png"
        fig.savefig(p, dpi=120, bbox_inches="tight")
        plt.close(fig)
        paths.append(p)
    # 3. distance to CALI per pair
    fig, ax = plt.subplots(figsize=(11, 4.5))
    names = [f"{r['views'][0]}-{r['views'][1]}" for r in doc["pairs"]]
    methods = list(METHODS) + (["LINKED"] if "linked" in doc else [])
    for m in methods:
        ax.plot(range(len(names)), [r["distance"].get(m, np.nan) for r in doc["pairs"]], "o-", ms=3, lw=1,
                color=_COLORS[m], label=_label(m))
    step = max(1, -(-len(names) // 30))  # at most 30 tick labels
    ax.set_xticks(range(0, len(names), step))
    ax.set_xticklabels(names[::step], rotation=60, ha="right", fontsize=8)
    ax.tick_params(axis="y", labelsize=9)
    ax.set_xlabel("pair of views i-j" + (f" (every {step}th labelled)" if step > 1 else ""))
    ax.set_ylabel("Zhang distance to CALI [px]")
    ax.set_title(f"{doc['dataset']}: distance of each estimated F to the calibrated cameras' F (CALI), per pair")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    p = outdir / "distance_per_pair.png"
    fig.savefig(p, dpi=120, bbox_inches="tight")
    plt.close(fig)
    paths.append(p)
    return paths
