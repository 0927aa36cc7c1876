"""What ``mmac thesis`` and ``mmac run`` write: results, figures, replay pages, the claims table.

One run named ``name`` in ``out_dir``:

    <name>.npz, <name>.json        the result (SimulationResult.save; mmac.load_result reads it)
    <name>_<kind>.png              its figures (mmac.plots.run_figures)
    <name>.html                    a self-contained replay page (mmac.replay.save_html)

The thesis reproduction (``write_thesis``) writes one such result and replay page per
scenario (``case_I_single`` ...), the thesis figures as ``figures/figure_3_1.png`` ...,
and the claims table as ``claims.json`` and ``claims.md``.

Existing files are never overwritten unless ``force`` is given: the check is made for
every file a job will write before the job starts (:func:`refuse_overwrite`), so a
long run is not lost to a refusal at its end. A path that is not a regular file (a
symlink, a device, a FIFO) is refused even with ``force``, and every file is written
atomically (:mod:`mmac.files`): an interrupted job leaves complete files or none.
"""

from __future__ import annotations

import json
import os
from dataclasses import asdict, dataclass, field
from pathlib import Path

from .errors import MmacError
from .results import SimulationResult

__all__ = [
    "RunArtifacts",
    "claims_paths",
    "claims_text",
    "refuse_overwrite",
    "run_paths",
    "thesis_paths",
    "write_claims",
    "write_replay",
    "write_run",
    "write_thesis",
]

FIGURES_DIR = "figures"


@dataclass(frozen=True)
class RunArtifacts:
    """The files written for one run: the result (``npz``, ``json``), ``figures`` {kind: path},
    and the ``replay`` page (None if not written)."""

    name: str
    npz: Path
    json: Path
    figures: dict = field(default_factory=dict)
    replay: Path | None = None

    def paths(self) -> list[Path]:
        return [self.npz, self.json, *self.figures.values(), *([self.replay] if self.replay else [])]


# ============================================================================ paths
def _result_paths(out_dir, name: str) -> tuple[Path, Path]:
    return Path(out_dir) / f"{name}.npz", Path(out_dir) / f"{name}.json"


def run_paths(out_dir, name: str, n_models: int, *, figures: bool = True, replay: bool = True,
              signal_names=None) -> list[Path]:
    """Every file :func:`write_run` writes for a run of ``n_models`` models whose
    controller records ``signal_names``."""
    from .plots import run_figure_paths

    out = list(_result_paths(out_dir, name))
    if figures:
        out += list(run_figure_paths(out_dir, name, n_models, signal_names).values())
    if replay:
        out.append(Path(out_dir) / f"{name}.html")
    return out


def claims_paths(out_dir) -> tuple[Path, Path]:
    """``claims.json`` and ``claims.md`` in ``out_dir``."""
    return Path(out_dir) / "claims.json", Path(out_dir) / "claims.md"


def thesis_paths(out_dir, keys, *, replay: bool = True) -> list[Path]:
    """Every file :func:`write_thesis` writes for the runs ``keys`` ((case, scheme) pairs)."""
    from .thesis_figures import thesis_figure_paths

    out = list(claims_paths(out_dir))
    for case, scheme in keys:
        name = f"case_{case}_{scheme}"
        out += list(_result_paths(out_dir, name))
        if replay:
            out.append(Path(out_dir) / f"{name}.html")
    out += list(thesis_figure_paths(Path(out_dir) / FIGURES_DIR, keys).values())
    return out


def refuse_overwrite(paths, *, force: bool, elsewhere: str = "another output folder") -> None:
    """Raise :class:`~mmac.errors.MmacError` naming the first of ``paths`` that exists, unless
    ``force``; and, even with ``force``, naming the first one that exists but is not a
    regular file (a symlink, even a broken one, a device, a FIFO, a folder:
    :func:`mmac.files.check_target`), which no artifact may be written through.
    ``elsewhere``: what the message suggests choosing instead ("another file name" for a
    command that writes one file the user named)."""
    from .files import check_target

    paths = [Path(p) for p in paths]
    for p in paths:
        check_target(p)
    if force:
        return
    existing = [p for p in paths if os.path.lexists(p)]
    if existing:
        more = f" (and {len(existing) - 1} more file(s) this job would write)" if len(existing) > 1 else ""
        raise MmacError(f"{existing[0]} exists{more}: refusing to overwrite existing results; "
                        f"use --force (force=True) to overwrite, or choose {elsewhere}")


# ============================================================================ writing
def write_replay(result: SimulationResult, path, *, robot=None) -> Path:
    """A self-contained HTML replay page of ``result`` at ``path`` (:func:`mmac.replay.save_html`)."""
    from .replay import save_html

    return Path(save_html(result, path, robot=robot))


def write_run(result: SimulationResult, out_dir, name: str, *, truth=None, robot=None, force: bool = False,
              figures: bool = True, replay: bool = True, save: bool = True, par=None) -> RunArtifacts:
    """Write one run's artifacts into ``out_dir`` (see the module doc); returns their paths.

    Args:
        truth: (θ*, θ_D*, θ_C*) of the plant, for the parameter-error figures (else the
            estimates are drawn).
        robot: the arm for the replay page (default: rebuilt from ``result.info``).
        force: overwrite existing files (else :class:`~mmac.errors.MmacError`, before anything is written).
        figures, replay: write the PNG figures / the replay page.
        save: write the result files (False when the run already saved them, e.g. through
            ``simulate(save_path=...)``).
    """
    from .plots import run_figures

    N = result.n_models
    paths = run_paths(out_dir, name, N, figures=figures, replay=replay, signal_names=tuple(result.signals))
    refuse_overwrite(paths if save else paths[2:], force=force)
    npz, js = _result_paths(out_dir, name)
    try:
        Path(out_dir).mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise MmacError(f"{out_dir}: cannot create the output folder ({exc.strerror or exc})") from exc
    if save:
        npz, js = result.save(Path(out_dir) / name)
    figs = run_figures(result, out_dir, name, truth=truth, par=par) if figures else {}
    page = write_replay(result, Path(out_dir) / f"{name}.html", robot=robot) if replay else None
    return RunArtifacts(name, npz, js, figs, page)


def claims_text(items) -> str:
    """The claims as a plain-text table: #, verdict, claim, thesis, ours (one line each)."""
    head = ("#", "verdict", "claim", "thesis", "ours")
    rows = [(str(k + 1), "reproduced" if c.reproduced else "NOT reproduced", f"{c.claim} ({c.source})", c.thesis, c.ours)
            for k, c in enumerate(items)]
    widths = [max(len(r[j]) for r in [head, *rows]) for j in range(4)]
    lines = ["  ".join(f"{x:<{w}}" for x, w in zip(r[:4], widths)) + "  " + r[4] for r in [head, *rows]]
    lines.insert(1, "  ".join("-" * w for w in widths) + "  " + "-" * 4)
    n_ok = sum(c.reproduced for c in items)
    lines.append(f"{n_ok} of {len(items)} claims reproduced")
    return "\n".join(lines)


def write_claims(items, out_dir, *, force: bool = False, settings: dict | None = None) -> tuple[Path, Path]:
    """The claims as ``claims.json`` (every field of each :class:`~mmac.thesis.Claim`, plus
    ``settings``) and ``claims.md`` (the Markdown table). Returns both paths."""
    from .files import write_atomic
    from .thesis import claims_table

    js, md = claims_paths(out_dir)
    refuse_overwrite([js, md], force=force)
    try:
        Path(out_dir).mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise MmacError(f"{out_dir}: cannot create the output folder ({exc.strerror or exc})") from exc
    n_ok = sum(c.reproduced for c in items)
    data = json.dumps({"settings": settings or {}, "reproduced": n_ok, "total": len(items),
                       "claims": [asdict(c) for c in items]}, indent=2, ensure_ascii=False)
    what = ""
    if settings:
        what = " (" + "; ".join(f"{k}: {', '.join(map(str, v)) if isinstance(v, list) else v}"
                                for k, v in settings.items()) + ")"
    table = (f"# Thesis claims, reproduced or not{what}\n\n{claims_table(items)}\n\n"
             f"{n_ok} of {len(items)} claims reproduced.\n")
    write_atomic({js: lambda f: f.write(data.encode("utf-8")), md: lambda f: f.write(table.encode("utf-8"))},
                 what="claims table")
    return js, md


def write_thesis(items, runs: dict, out_dir, *, force: bool = False, replay: bool = True, save: bool = True,
                 settings: dict | None = None) -> dict:
    """Write the thesis reproduction's artifacts (see the module doc) for ``runs``
    ({(case, scheme): result}) and the claims ``items``. ``save=False`` when the runs were
    already saved under ``out_dir`` (``reproduce(save_dir=out_dir)``).

    Returns {"claims": (json, md), "figures": {number: path}, "runs": {(case, scheme): RunArtifacts}}.
    """
    from .thesis_figures import thesis_figures

    paths = thesis_paths(out_dir, runs, replay=replay)
    refuse_overwrite(paths if save else [p for p in paths if p.suffix not in (".npz", ".json") or p.stem == "claims"],
                     force=force)
    out_runs = {}
    for (case, scheme), res in runs.items():
        out_runs[(case, scheme)] = write_run(res, out_dir, f"case_{case}_{scheme}", force=True, figures=False,
                                             replay=replay, save=save)
    figs = thesis_figures(runs, Path(out_dir) / FIGURES_DIR)
    claims = write_claims(items, out_dir, force=True, settings=settings)
    return {"claims": claims, "figures": figs, "runs": out_runs}
