"""Simulation results: arrays, metrics, and saving to ``.npz`` + ``.json``.

Metric definitions (stated here once):

- convergence time at tolerance ``tol``: the first recorded time after which
  ‖e(t)‖∞ ≤ tol for the rest of the run (0 if it never exceeds tol; ``None`` if it
  still exceeds tol at the end).
- overshoot of joint j: the largest excursion of e_j on the side opposite to its
  initial sign, max(0, max_t(−sign(e_j(0)) e_j(t))).
- ISE: ∫ ‖e‖² dt (trapezoidal), per joint and total.
- peak |u| per joint.
"""

from __future__ import annotations

import json
import os
import secrets
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from .errors import MmacError

#: Names of the arrays a result holds (all saved in the .npz).
ARRAYS = ("t", "q", "dq", "e", "u", "sigma", "J", "theta", "theta_D", "theta_C", "s_hat", "s_tilde", "V")


@dataclass(frozen=True)
class SimulationResult:
    """One closed-loop run, sampled at the control instants.

    t: (K,) times;  q, dq, e: (K, nv) joint states and tracking error e = q − q_d;
    u: (K, nv) applied torque;  sigma: (K,) applied model (0-based; −1 for a fixed
    controller);  J: (K, N) costs (4.16);  theta: (K, N, m), theta_D: (K, N, m_D),
    theta_C: (K, N, m_C) estimates;  s_hat, s_tilde: (K, N, nv) predictor states and
    prediction errors;  V: (K, N) Lyapunov functions (3.22)/(4.18) with the plant's
    true parameters (NaN if the plant lies outside the parametrization).
    switches: the switch log, dicts with t, tick, from_model, to_model (0-based), J.
    info: run settings (method, dt, ...) and ``status`` ("complete" or the failure).
    """

    t: np.ndarray
    q: np.ndarray
    dq: np.ndarray
    e: np.ndarray
    u: np.ndarray
    sigma: np.ndarray
    J: np.ndarray
    theta: np.ndarray
    theta_D: np.ndarray
    theta_C: np.ndarray
    s_hat: np.ndarray
    s_tilde: np.ndarray
    V: np.ndarray
    switches: list = field(default_factory=list)
    info: dict = field(default_factory=dict)

    @property
    def complete(self) -> bool:
        return self.info.get("status") == "complete"

    # ------------------------------------------------------------------ metrics
    def convergence_time(self, tol: float) -> float | None:
        """First time after which ‖e‖∞ ≤ tol until the end (see module doc)."""
        err = np.abs(self.e).max(axis=1)
        above = np.flatnonzero(err > tol)
        if above.size == 0:
            return 0.0
        k = above[-1]
        return None if k + 1 >= self.t.size else float(self.t[k + 1])

    def overshoot(self) -> np.ndarray:
        """Per joint: the largest excursion of e_j opposite to the sign of e_j(0)."""
        sign = np.sign(self.e[0])
        sign[sign == 0] = 1.0
        return np.maximum(0.0, (-sign[None, :] * self.e).max(axis=0))

    def ise(self) -> np.ndarray:
        """∫ e_j² dt per joint (trapezoidal)."""
        if self.t.size < 2:
            return np.zeros(self.e.shape[1])
        return np.trapezoid(self.e**2, self.t, axis=0)

    def metrics(self, tolerances=(0.02, 0.05)) -> dict:
        """Convergence times at ``tolerances``, overshoot, ISE, peak |u|, switch log."""
        ise = self.ise()
        return {
            "convergence_time": {f"{tol:g}": self.convergence_time(tol) for tol in tolerances},
            "convergence_definition": "first time after which max_j |e_j| <= tol until the end",
            "overshoot": self.overshoot().tolist(),
            "ise": ise.tolist(),
            "ise_total": float(ise.sum()),
            "peak_abs_u": np.abs(self.u).max(axis=0).tolist() if self.u.size else [],
            "final_sigma": int(self.sigma[-1]) if self.sigma.size else None,
            "final_J": self.J[-1].tolist() if self.J.size else [],
            "switches": [dict(s) for s in self.switches],
            "t_end": float(self.t[-1]) if self.t.size else None,
            "status": self.info.get("status"),
        }

    # ------------------------------------------------------------------ files
    def save(self, path, *, tolerances=(0.02, 0.05)) -> tuple[Path, Path]:
        """Write ``path.npz`` (the arrays, under their names) and ``path.json`` (metrics, info).

        The files are written atomically: to temporary files in the same folder, then
        renamed over the targets, so an interrupted save leaves the old files (or none),
        never a truncated one.
        """
        path = _stem(path)
        try:
            path.parent.mkdir(parents=True, exist_ok=True)
        except OSError as exc:
            raise MmacError(f"{path.parent}: cannot create the results folder ({exc})") from exc
        npz, js = path.with_suffix(".npz"), path.with_suffix(".json")
        # the two files are renamed one after the other; a token written into both lets
        # load_result tell a pair apart from a new .npz beside an old .json (a crash between)
        token = secrets.token_hex(8)
        text = json.dumps({"metrics": self.metrics(tolerances), "info": self.info, "pair": token}, indent=2,
                          default=_json_default)
        _write_atomic({
            npz: lambda f: np.savez_compressed(f, **{name: getattr(self, name) for name in ARRAYS}, pair=np.array(token)),
            js: lambda f: f.write(text.encode()),
        })
        return npz, js


def _stem(path) -> Path:
    """``path`` without a ``.npz``/``.json`` suffix."""
    if not isinstance(path, (str, os.PathLike)):
        raise MmacError(f"path: expected a file path (str or Path), got {type(path).__name__} {path!r}")
    path = Path(path)
    return path.with_suffix("") if path.suffix in (".npz", ".json") else path


def _write_atomic(files) -> None:
    """Write ``{target: write}`` (``write(f)`` fills a binary file) atomically, never through
    a symlink (:func:`mmac.files.write_atomic`): temporary files next to their targets,
    renamed over them once all are written."""
    from .files import write_atomic

    write_atomic(files, what="result")


def _json_default(obj):
    if isinstance(obj, np.ndarray):
        return obj.tolist()
    if isinstance(obj, (np.floating, np.integer)):
        return obj.item()
    return str(obj)


def load_result(path) -> SimulationResult:
    """Read a result written by :meth:`SimulationResult.save` (give either file or the stem)."""
    path = _stem(path)
    npz, js = path.with_suffix(".npz"), path.with_suffix(".json")
    for f in (npz, js):
        if not f.is_file():
            raise MmacError(f"{f}: no such result file")
    try:
        with np.load(npz, allow_pickle=False) as data:
            missing = [n for n in ARRAYS if n not in data.files]
            if missing:
                raise MmacError(f"{npz}: not an mmac result (missing arrays {missing})")
            arrays = {n: data[n] for n in ARRAYS}
            npz_token = str(data["pair"]) if "pair" in data.files else None
    except MmacError:
        raise
    except Exception as exc:  # zipfile.BadZipFile, ValueError, OSError, EOFError
        raise MmacError(f"{npz}: not a readable .npz result ({type(exc).__name__}: {exc})") from exc
    try:
        meta = json.loads(js.read_text())
        switches, info = meta["metrics"]["switches"], meta["info"]
    except (ValueError, KeyError, TypeError, OSError) as exc:
        raise MmacError(f"{js}: not an mmac result's metadata ({type(exc).__name__}: {exc})") from exc
    if meta.get("pair") != npz_token:
        raise MmacError(f"{npz} and {js} are not one result (written by different saves, e.g. one interrupted "
                        f"between its two renames): pair tokens {npz_token!r} and {meta.get('pair')!r}")
    return SimulationResult(**arrays, switches=switches, info=info)
