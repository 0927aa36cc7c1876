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

#: The arrays every result holds, whatever its controller (saved in the .npz under these names).
CORE = ("t", "q", "dq", "e", "u", "sigma")
#: The arrays of the thesis scheme's results before results held named signals: files
#: written then are read with these as their signals.
LEGACY_SIGNALS = ("J", "theta", "theta_D", "theta_C", "s_hat", "s_tilde", "V")


@dataclass(frozen=True)
class SimulationResult:
    """One closed-loop run, sampled at the control instants.

    t: (K,) times;  q, dq, e: (K, nv) joint states and tracking error e = q − q_d;
    u: (K, nv) applied torque;  sigma: (K,) applied model (0-based; −1 for a law
    without models).
    signals: the controller's named signals ({name: (K, *shape)}, its
    :attr:`~mmac.Controller.signal_specs`), also readable as attributes: for the
    thesis scheme J (K, N) costs (4.16), theta (K, N, m), theta_D (K, N, m_D),
    theta_C (K, N, m_C) estimates, s_hat, s_tilde (K, N, nv) predictor states and
    prediction errors, V (K, N) Lyapunov functions (3.22)/(4.18) with the plant's true
    parameters (NaN if the plant lies outside the parametrization).
    specs: {name: {shape, label, unit, kind, per_model}} of the signals (how figures
    and the replay page show them).
    switches: the controller's decision log (for the thesis scheme, dicts with t, tick,
    from_model, to_model (0-based), J).
    info: run settings (method, dt, ...) and ``status`` ("complete" or the failure).
    """

    t: np.ndarray
    q: np.ndarray
    dq: np.ndarray
    e: np.ndarray
    u: np.ndarray
    sigma: np.ndarray
    signals: dict = field(default_factory=dict)
    specs: dict = field(default_factory=dict)
    switches: list = field(default_factory=list)
    info: dict = field(default_factory=dict)

    def __post_init__(self):
        # a signal given without its description gets a plain one (its shape as it is)
        missing = {name: {"shape": list(np.shape(a)[1:]), "label": name, "unit": "", "kind": "state",
                          "per_model": name in LEGACY_SIGNALS} for name, a in self.signals.items() if name not in self.specs}
        if missing:
            object.__setattr__(self, "specs", {**self.specs, **missing})

    def __getattr__(self, name):
        # a controller's signal as an attribute (result.theta); only for names not found otherwise
        if name.startswith("__"):
            raise AttributeError(name)
        signals = self.__dict__.get("signals", {})
        if name in signals:
            return signals[name]
        raise AttributeError(f"this result has no signal {name!r} (its controller, {self.info.get('controller')}, "
                             f"records {sorted(signals) or 'none'})")

    @property
    def n_models(self) -> int:
        """N, the number of models of the controller that ran (0 for a law without models)."""
        N = self.info.get("N")
        if isinstance(N, int) and not isinstance(N, bool):
            return N
        J = self.signals.get("J")
        return J.shape[1] if J is not None and J.ndim == 2 else 0

    @property
    def complete(self) -> bool:
        return self.info.get("status") == "complete"

    # ------------------------------------------------------------------ metrics
    def convergence_time(self, tol: float) -> float | None:
        """First time after which ‖e‖∞ ≤ tol until the end (see module doc); None for an
        empty result."""
        if self.t.size == 0:
            return None
        err = np.abs(self.e).max(axis=1)
        above = np.flatnonzero(err > tol)
        if above.size == 0:
            return 0.0
        k = above[-1]
        return None if k + 1 >= self.t.size else float(self.t[k + 1])

    def overshoot(self) -> np.ndarray:
        """Per joint: the largest excursion of e_j opposite to the sign of e_j(0)."""
        if self.t.size == 0:
            return np.zeros(self.e.shape[1] if self.e.ndim == 2 else 0)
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
            "final_J": self.signals["J"][-1].tolist() if "J" in self.signals and self.signals["J"].size else [],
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
        text = json.dumps({"metrics": self.metrics(tolerances), "info": self.info, "signals": self.specs, "pair": token},
                          indent=2, default=_json_default)
        arrays = {name: getattr(self, name) for name in CORE}
        clash = sorted(set(self.signals) & (set(CORE) | {"pair"}))
        if clash:
            raise MmacError(f"signal names {clash} clash with a result's own arrays: rename the controller's signals")
        arrays.update(self.signals)
        _write_atomic({
            npz: lambda f: np.savez_compressed(f, **arrays, pair=np.array(token)),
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


#: The largest result metadata (.json) load_result reads: its arrays live in the .npz.
MAX_JSON_BYTES = 64 << 20


def load_result(path) -> SimulationResult:
    """Read a result written by :meth:`SimulationResult.save` (give either file or the stem).

    What it reads is checked before it is returned (a result file may come from anyone):
    the arrays' types and shapes (t (K,) finite and increasing; q, q̇, e, u (K, nv);
    σ (K,) integer model indices; each signal (K, *shape) as its metadata declares), the
    number of models N against them, and the metadata's types. Anything else is an
    :class:`~mmac.errors.MmacError` naming the file and the entry.
    """
    path = _stem(path)
    npz, js = path.with_suffix(".npz"), path.with_suffix(".json")
    for f in (npz, js):
        if not f.is_file():
            raise MmacError(f"{f}: no such result file")
    try:
        data = np.load(npz, allow_pickle=False)
    except Exception as exc:  # zipfile.BadZipFile, ValueError, OSError, EOFError
        raise MmacError(f"{npz}: not a readable .npz result ({type(exc).__name__}: {exc})") from exc
    with data:
        try:
            if js.stat().st_size > MAX_JSON_BYTES:
                raise MmacError(f"{js}: {js.stat().st_size} bytes is too large for a result's metadata (at most {MAX_JSON_BYTES})")
            meta = json.loads(js.read_text())
            switches, info = meta["metrics"]["switches"], meta["info"]
            specs = meta.get("signals", {name: {} for name in LEGACY_SIGNALS})
        except (ValueError, KeyError, TypeError, OSError, RecursionError) as exc:
            raise MmacError(f"{js}: not an mmac result's metadata ({type(exc).__name__}: {exc})") from exc
        if not isinstance(info, dict) or not isinstance(switches, list) or not all(isinstance(x, dict) for x in switches):
            raise MmacError(f"{js}: not an mmac result's metadata (info must be an object and switches a list of objects)")
        if not isinstance(specs, dict) or not all(isinstance(k, str) and isinstance(v, dict) for k, v in specs.items()):
            raise MmacError(f"{js}: 'signals' must map signal names to their descriptions")
        names = CORE + tuple(specs)
        try:
            missing = [n for n in names if n not in data.files]
            if missing:
                raise MmacError(f"{npz}: not an mmac result (missing arrays {missing})")
            arrays = {n: data[n] for n in names}
            npz_token = str(data["pair"]) if "pair" in data.files else None
        except MmacError:
            raise
        except Exception as exc:  # zipfile.BadZipFile, ValueError, OSError, EOFError
            raise MmacError(f"{npz}: not a readable .npz result ({type(exc).__name__}: {exc})") from exc
    if meta.get("pair") != npz_token:
        raise MmacError(f"{npz} and {js} are not one result (written by different saves, e.g. one interrupted "
                        f"between its two renames): pair tokens {npz_token!r} and {meta.get('pair')!r}")
    core = {n: arrays.pop(n) for n in CORE}
    _check_arrays(npz, core, arrays, specs, info)
    return SimulationResult(**core, signals=arrays, specs=specs, switches=switches, info=info)


def _check_arrays(npz: Path, core: dict, signals: dict, specs: dict, info: dict) -> None:
    """Raise MmacError unless the arrays of a loaded result are consistent (load_result)."""

    def bad(what):
        raise MmacError(f"{npz}: {what}")

    for name, a in list(core.items()) + list(signals.items()):
        if a.dtype.kind not in "fiub" or a.dtype.hasobject:
            bad(f"array {name!r} has dtype {a.dtype}, expected numbers")
    t = core["t"]
    if t.ndim != 1:
        bad(f"t has shape {t.shape}, expected (K,)")
    K = t.size
    if not np.all(np.isfinite(t)) or (K > 1 and not np.all(np.diff(t) > 0)):
        bad("t must be finite and strictly increasing")
    q = core["q"]
    if q.ndim != 2 or q.shape[0] != K:
        bad(f"q has shape {q.shape}, expected ({K}, nv)")
    for name in ("dq", "e", "u"):
        if core[name].shape != q.shape:
            bad(f"{name} has shape {core[name].shape}, expected {q.shape} as q")
    sigma = core["sigma"]
    if sigma.shape != (K,) or sigma.dtype.kind not in "iu":
        bad(f"sigma has shape {sigma.shape} and dtype {sigma.dtype}, expected ({K},) integers")
    N = info.get("N", None)
    per_model = [n for n, spec in specs.items() if spec.get("per_model", n in LEGACY_SIGNALS)]
    sizes = {signals[n].shape[1] for n in per_model if signals[n].ndim >= 2}
    if len(sizes) > 1:
        bad(f"the per-model signals {per_model} disagree on the number of models ({sorted(sizes)})")
    if N is None:
        N = sizes.pop() if sizes else 0
    if isinstance(N, bool) or not isinstance(N, int) or N < 0 or (sizes and N not in sizes) or (not sizes and N != 0):
        bad(f"info N = {N!r} does not match its per-model signals (N = {sorted(sizes) or 0})")
    if K and (sigma.min() < -1 or sigma.max() >= max(N, 0) and sigma.max() != -1):
        bad(f"sigma holds model indices outside -1 … {N - 1}: {sigma.min()} … {sigma.max()}")
    for name, a in signals.items():
        shape = specs[name].get("shape")
        if a.ndim == 0 or a.shape[0] != K:
            bad(f"signal {name!r} has shape {a.shape}, expected {K} instants first")
        if shape is not None and (not isinstance(shape, list) or list(a.shape[1:]) != shape):
            bad(f"signal {name!r} has shape {a.shape}, its metadata says ({K}, {', '.join(map(str, shape or []))})")
