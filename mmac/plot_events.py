"""Plant events in figures: a dotted vertical line at each event of a run
(``info["events"]``, :mod:`mmac.plant`) in every axes, named above the top row."""

from __future__ import annotations

from matplotlib.figure import Figure

from .results import SimulationResult

__all__ = ["mark_events", "plant_events"]


def plant_events(results) -> list[dict]:
    """The plant events (``info["events"]``: t, tick, what) of one result or of several
    (each time once)."""
    runs = [results] if isinstance(results, SimulationResult) else list(results)
    seen: dict[float, dict] = {}
    for res in runs:
        for e in res.info.get("events", []) or []:
            if isinstance(e, dict) and isinstance(e.get("t"), (int, float)):
                seen.setdefault(float(e["t"]), e)
    return [seen[t] for t in sorted(seen)]


def mark_events(fig: Figure, results) -> Figure:
    """A dotted vertical line at every plant event of ``results`` (one result, or several)
    in every axes of ``fig``, named (pick-up, put-down, scale) above the top row. Drawn by
    :func:`run_figures` and :func:`overlay`; call it on a figure of your own."""
    events = plant_events(results)
    if not events:
        return fig
    axes = [ax for ax in fig.axes if ax.get_label() != "<colorbar>"]
    top = max(ax.get_position().y1 for ax in axes) if axes else None
    for ax in axes:
        for e in events:
            ax.axvline(float(e["t"]), color="0.25", ls=":", lw=1.0, zorder=0.5, label="_event")
        if top is not None and abs(ax.get_position().y1 - top) < 1e-9:
            for e in events:
                ax.text(float(e["t"]), 1.0, f" {e.get('what', 'event')}", transform=ax.get_xaxis_transform(),
                        fontsize=6.5, color="0.25", va="bottom", ha="left", clip_on=False)
    return fig
