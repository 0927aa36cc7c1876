"""The report of a sweep (``DIR/summary.json``, ``DIR/summary.md``, ``DIR/figures/``; docs/sweeps.md).

For every ordered pair of schemes (a, b) and every metric of :data:`mmac.sweeps.METRICS`
(lower is better for each), over the samples where both runs are ``ok``: the win rate
of a over b (the fraction of samples where a's value is strictly lower; ties, e.g. both
never converged, count as neither), with its Wilson score interval, and the paired
differences a − b and ratios a / b (median and quartiles; histograms and ECDFs in the
figures). With a ``[grid]``, the same per grid point. The runs that diverged or failed
are listed with their messages.
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import scipy.stats

from .sweeps import METRICS, read_rows

__all__ = ["compare_pair", "report", "wilson_interval"]

FIGURES_DIR = "figures"
#: The metrics the Markdown tables show (summary.json has every one).
HEADLINE = ("conv_time_0.02", "conv_time_0.05", "overshoot", "ise", "rms_e", "peak_u")


def wilson_interval(wins: int, n: int, confidence: float = 0.95) -> tuple[float, float]:
    """The Wilson score interval of a binomial proportion wins / n (E. B. Wilson, "Probable
    inference, the law of succession, and statistical inference", JASA 22 (1927) 209–212),
    as scipy computes it (``binomtest(...).proportion_ci(method="wilson")``); (0, 1) when n = 0."""
    if n == 0:
        return 0.0, 1.0
    ci = scipy.stats.binomtest(int(wins), int(n)).proportion_ci(confidence_level=confidence, method="wilson")
    return float(ci.low), float(ci.high)


def _quantiles(x: np.ndarray) -> dict:
    if x.size == 0:
        return {"n": 0}
    q = np.quantile(x, [0.05, 0.25, 0.5, 0.75, 0.95])
    return {"n": int(x.size), "mean": float(x.mean()), "q05": float(q[0]), "q25": float(q[1]), "median": float(q[2]),
            "q75": float(q[3]), "q95": float(q[4])}


def compare_pair(a: np.ndarray, b: np.ndarray) -> dict:
    """Win rate of a over b (lower wins) with its Wilson interval, ties and losses, and the
    paired differences a − b and ratios a / b where both are finite (ratios where b > 0)."""
    a, b = np.asarray(a, float), np.asarray(b, float)
    n = int(a.size)
    wins, losses = int(np.sum(a < b)), int(np.sum(a > b))
    lo, hi = wilson_interval(wins, n)
    finite = np.isfinite(a) & np.isfinite(b)
    pos = finite & (b > 0)
    return {"n": n, "wins": wins, "losses": losses, "ties": n - wins - losses, "win_rate": wins / n if n else None,
            "wilson95": [lo, hi], "difference": _quantiles(a[finite] - b[finite]), "ratio": _quantiles(a[pos] / b[pos]),
            "a_not_finite": int(np.sum(~np.isfinite(a))), "b_not_finite": int(np.sum(~np.isfinite(b)))}


def _paired(rows: dict, schemes, mask=None) -> dict:
    """{scheme: {sample: row index}} of the ok runs (within ``mask``)."""
    ok = rows["status"] == "ok"
    if mask is not None:
        ok = ok & mask
    out = {s: {} for s in schemes}
    for i in np.flatnonzero(ok):
        out[rows["scheme"][i]][int(rows["sample"][i])] = i
    return out


def _comparisons(rows: dict, schemes, mask=None) -> dict:
    by = _paired(rows, schemes, mask)
    result = {}
    for a in schemes:
        for b in schemes:
            if a == b:
                continue
            common = sorted(set(by[a]) & set(by[b]))
            ia = np.array([by[a][k] for k in common], int)
            ib = np.array([by[b][k] for k in common], int)
            result[f"{a} vs {b}"] = {m: compare_pair(rows[m][ia], rows[m][ib]) for m in METRICS}
    return result


def _figures(rows: dict, schemes, out: Path) -> list[str]:
    """One figure per metric: histograms of the paired differences and ECDFs of the ratios."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from .files import write_atomic

    by = _paired(rows, schemes)
    pairs = [(a, b) for i, a in enumerate(schemes) for b in schemes[i + 1:]]
    written = []
    (out / FIGURES_DIR).mkdir(exist_ok=True)
    for m in METRICS:
        fig, (ax1, ax2) = plt.subplots(1, 2, figsize=(10, 3.6))
        drawn = False
        for a, b in pairs:
            common = sorted(set(by[a]) & set(by[b]))
            va = np.array([rows[m][by[a][k]] for k in common], float)
            vb = np.array([rows[m][by[b][k]] for k in common], float)
            fin = np.isfinite(va) & np.isfinite(vb)
            if not fin.any():
                continue
            drawn = True
            ax1.hist(va[fin] - vb[fin], bins=min(40, max(5, int(np.sqrt(fin.sum())))), alpha=0.6, label=f"{a} − {b}")
            pos = fin & (vb > 0)
            r = np.sort(va[pos] / vb[pos])
            if r.size:
                ax2.step(r, np.arange(1, r.size + 1) / r.size, where="post", label=f"{a} / {b}")
        if not drawn:
            plt.close(fig)
            continue
        ax1.axvline(0.0, color="k", lw=0.8)
        ax1.set(title=f"{m}: paired differences", xlabel="difference", ylabel="samples")
        ax2.axvline(1.0, color="k", lw=0.8)
        ax2.set(title=f"{m}: ECDF of the paired ratios", xlabel="ratio", ylabel="fraction of samples")
        for ax in (ax1, ax2):
            if ax.get_legend_handles_labels()[0]:
                ax.legend(fontsize=8)
        fig.tight_layout()
        path = out / FIGURES_DIR / f"{m}.png"
        write_atomic({path: lambda f, fig=fig: fig.savefig(f, format="png", dpi=100)}, what="sweep figure")
        plt.close(fig)
        written.append(str(path.relative_to(out)))
    return written


def _fmt_rate(c: dict) -> str:
    if not c["n"]:
        return "—"
    lo, hi = c["wilson95"]
    return f"{100 * c['win_rate']:.0f}% [{100 * lo:.0f}, {100 * hi:.0f}] (n={c['n']}, ties {c['ties']})"


def _markdown(summary: dict) -> str:
    lines = [f"# Sweep {summary['name']}", "",
             f"{summary['rows']} runs ({summary['samples']} samples × {len(summary['schemes'])} schemes: "
             f"{', '.join(summary['schemes'])}); status: "
             + ", ".join(f"{k} {v}" for k, v in summary["status"].items())
             + (f". The folder also holds the rows of {summary['samples_not_reported']} more sample(s), from a run "
                "with more draws; --draws reports on them." if summary.get("samples_not_reported") else ""), "",
             ("Win rate of the first scheme over the second (lower is better; Wilson 95% interval), and the median "
              "paired difference and ratio, over the samples where both runs are ok. `inf` convergence time: not "
              "within the run."), ""]
    for pair, metrics in summary["comparisons"].items():
        a, b = pair.split(" vs ")
        if summary["schemes"].index(a) > summary["schemes"].index(b):
            continue
        lines += [f"## {pair}", "", "| metric | win rate of " + a + " | median difference | median ratio |", "|---|---|---|---|"]
        for m in METRICS:
            c = metrics[m]
            d, r = c["difference"], c["ratio"]
            lines.append(f"| {m} | {_fmt_rate(c)} | {d.get('median', float('nan')):.4g} | {r.get('median', float('nan')):.4g} |")
        lines.append("")
    if summary.get("points"):
        lines += ["## By grid point", ""]
        for p in summary["points"]:
            values = ", ".join(f"{k} = {v}" for k, v in p["grid"].items())
            lines.append(f"### point {p['point']}: {values}")
            lines.append("")
            lines += ["| pair | " + " | ".join(HEADLINE) + " |", "|---" * (len(HEADLINE) + 1) + "|"]
            for pair, metrics in p["comparisons"].items():
                lines.append(f"| {pair} | " + " | ".join(_fmt_rate(metrics[m]) for m in HEADLINE) + " |")
            lines.append("")
    bad = summary["not_ok"]
    lines += [f"## Runs that diverged or failed ({len(bad)})", ""]
    if bad:
        lines += ["| sample | scheme | status | t_end | message |", "|---|---|---|---|---|"]
        for r in bad[:100]:
            lines.append(f"| {r['sample']} | {r['scheme']} | {r['status']} | {r['t_end']:.3g} | {r['message'][:200]} |")
        if len(bad) > 100:
            lines.append(f"| … | {len(bad) - 100} more in summary.json | | | |")
    else:
        lines.append("none")
    if summary["figures"]:
        lines += ["", "## Figures", ""] + [f"![{f}]({f})" for f in summary["figures"]]
    return "\n".join(lines) + "\n"


def report(out, spec=None, *, figures: bool = True) -> dict:
    """Write ``summary.json``, ``summary.md`` and the figures of the rows in ``out``; returns the summary.
    ``spec`` (the :class:`~mmac.sweep_spec.SweepSpec`) adds the grid values of every point."""
    from .errors import MmacError
    from .files import write_text_atomic

    out = Path(out)
    rows = read_rows(out)
    if not rows:
        raise MmacError(f"{out}: no sweep rows to report on ({out / 'runs.parquet'} is empty or missing)")
    beyond = 0
    if spec is not None:  # the spec's samples only: an earlier run with more draws left more rows (a sweep without a grid)
        keep = rows["sample"] < spec.samples
        beyond = int(np.unique(rows["sample"][~keep]).size)
        rows = {k: v[keep] for k, v in rows.items()}
        if not rows["sample"].size:
            raise MmacError(f"{out}: no rows of this sweep's {spec.samples} sample(s) to report on")
    schemes = [s.name for s in spec.schemes] if spec is not None else sorted(set(rows["scheme"]))
    status, counts = np.unique(rows["status"], return_counts=True)
    bad = [{"sample": int(rows["sample"][i]), "scheme": str(rows["scheme"][i]), "status": str(rows["status"][i]),
            "t_end": float(rows["t_end"][i]), "message": str(rows["message"][i])}
           for i in np.flatnonzero(rows["status"] != "ok")]
    summary = {"name": spec.name if spec is not None else out.name, "rows": int(rows["sample"].size),
               "samples": int(np.unique(rows["sample"]).size), "schemes": schemes,
               "status": {str(s): int(c) for s, c in zip(status, counts)},
               "comparisons": _comparisons(rows, schemes), "not_ok": bad, "samples_not_reported": beyond}
    if spec is not None and spec.grid:
        from .sweep_spec import grid_points

        summary["points"] = [{"point": p, "grid": g, "comparisons": _comparisons(rows, schemes, rows["point"] == p)}
                             for p, g in enumerate(grid_points(spec))]
    summary["figures"] = _figures(rows, schemes, out) if figures and len(schemes) > 1 else []
    text = json.dumps(_finite(summary), indent=1)
    write_text_atomic(out / "summary.json", text + "\n", what="sweep summary")
    write_text_atomic(out / "summary.md", _markdown(summary), what="sweep summary")
    return summary


def _finite(x):
    """JSON-safe: non-finite floats as strings ("inf", "nan")."""
    if isinstance(x, dict):
        return {k: _finite(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_finite(v) for v in x]
    if isinstance(x, (float, np.floating)):
        return float(x) if math.isfinite(x) else str(float(x))
    if isinstance(x, np.integer):
        return int(x)
    return x
