"""Monte Carlo and sensitivity sweeps on dask.distributed (``mmac sweep``; docs/sweeps.md).

:func:`sweep` runs every sample of a sweep file (:mod:`mmac.sweep_spec`) under every
scheme, on a ``dask.distributed`` cluster: a ``LocalCluster`` on this machine by
default, or an existing cluster given by its scheduler address. What crosses to a
worker is the sample's run-config dict (a few hundred bytes): the worker builds the
robot, the parametrization and the controller from it (:func:`run_task`), never
receiving a pickled robot or controller.

The rows are a Parquet dataset, ``DIR/runs.parquet/part-*.parquet`` (pyarrow), one row
per run: its sample, grid point, draw and scheme, its inputs (``in.<key path>``, a
vector one column per entry), its metrics (:func:`run_metrics`), its status (``ok``,
``diverged`` or ``failed``) and the error message. Rows are written in part files as
runs complete (each part written atomically), so an interrupted sweep keeps every
row it wrote; running the same sweep on the same folder again computes only the runs
whose rows are missing. ``DIR/sweep.json`` records the sweep's fingerprint: a folder
holds the rows of one sweep only.
"""

from __future__ import annotations

import hashlib
import json
import os
import secrets
import threading
import time
import warnings
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .errors import MmacError
from .sweep_spec import SweepSpec, load_sweep, parse_sweep

__all__ = ["METRICS", "WORKER_CACHE", "BuildCache", "SweepOutcome", "read_rows", "run_metrics", "run_task", "sweep", "worker_builds"]

RUNS_DIR = "runs.parquet"
RESULTS_DIR = "results"
TOLERANCES = (0.02, 0.05)
#: The metric columns of a row (lower is better for each): convergence times (inf: not
#: within the run), overshoot, ISE, peak |u|, RMS and peak ‖e‖, RMS ‖u‖, switches.
METRICS = ("conv_time_0.02", "conv_time_0.05", "overshoot", "ise", "peak_u", "rms_e", "peak_e", "rms_u", "switches")
_ONE_RUN = threading.Lock()
_FIXED = (("sample", "int64"), ("point", "int64"), ("draw", "int64"), ("scheme", "string"), ("status", "string"),
          ("message", "string"), ("warnings", "string"), ("t_end", "float64"), ("final_sigma", "int64"),
          ("elapsed_s", "float64"))


# ============================================================================ one run (on a worker)
class BuildCache(dict):
    """The robots and parametrizations a worker process has built, keyed by the parts of the
    run configuration they come from (``parse_config(..., reuse=)``): the samples of a sweep
    share their arm, so a worker builds it — and certifies its θ_D box, Assumption 3.1 —
    once, not once per run. Built inside the worker and never pickled across; at most
    ``limit`` entries (a sweep whose grid varies the arm builds again when it passes them)."""

    def __init__(self, limit: int = 16):
        super().__init__()
        self.limit, self.builds = limit, 0

    def __setitem__(self, key, value):
        if key not in self and len(self) >= self.limit:
            self.clear()
        self.builds += 1
        super().__setitem__(key, value)


#: This process's :class:`BuildCache` (one per Dask worker process).
WORKER_CACHE = BuildCache()


def worker_builds() -> int:
    """How many robots and parametrizations this process has built for sweep runs (on a
    cluster: ``client.run(worker_builds)``, one count per worker)."""
    return WORKER_CACHE.builds


def run_metrics(res) -> dict:
    """The row metrics of a :class:`~mmac.SimulationResult`: ``res.metrics()``'s convergence
    times (``inf`` when not within the run), largest overshoot, total ISE, largest peak
    |u_j|, final σ and switch count; plus RMS and peak of ‖e(t)‖₂ and RMS of ‖u(t)‖₂ over
    the samples. (The phase metrics of ``mmac compare`` would be added here, one column each.)
    """
    m = res.metrics(TOLERANCES)
    e = np.linalg.norm(res.e, axis=1) if res.e.size else np.zeros(1)
    u = np.linalg.norm(res.u, axis=1) if res.u.size else np.zeros(1)
    out = {f"conv_time_{tol:g}": (np.inf if m["convergence_time"][f"{tol:g}"] is None else m["convergence_time"][f"{tol:g}"])
           for tol in TOLERANCES}
    out.update(overshoot=float(max(m["overshoot"], default=0.0)), ise=m["ise_total"],
               peak_u=float(max(m["peak_abs_u"], default=0.0)), rms_e=float(np.sqrt(np.mean(e**2))), peak_e=float(e.max()),
               rms_u=float(np.sqrt(np.mean(u**2))), switches=float(len(m["switches"])), final_sigma=m["final_sigma"],
               t_end=m["t_end"])
    return out


def run_task(task: dict) -> dict:
    """Run one sample under one scheme and return its row. Runs on a worker: it builds
    the run from ``task["config"]`` (a run-config dict), so nothing but plain data crosses.

    The robot and the parametrization come from the process's :data:`WORKER_CACHE` once
    built. Runs in one process take turns (their warnings are recorded per run): parallel runs
    need worker processes, as the LocalCluster of :func:`sweep` has (one thread each).
    A :class:`~mmac.Diverged` run gives status ``diverged`` with its message and the time
    it stopped; any other error status ``failed`` with ``Type: message``.
    """
    from .config import parse_config
    from .errors import Diverged

    row = {k: task[k] for k in ("sample", "point", "draw", "scheme")}
    row.update(task["inputs"])
    row.update({m: np.nan for m in METRICS}, status="ok", message="", warnings="", t_end=np.nan, final_sigma=None)
    t0 = time.perf_counter()
    # warnings are process-wide state: runs that share a process (threaded workers) take turns,
    # so each row holds its own run's warnings and no other's
    with _ONE_RUN, warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        try:
            cfg = parse_config(task["config"], base_dir=task["base_dir"], source=f"sample {task['sample']} ({task['scheme']})",
                               reuse=WORKER_CACHE)
            res = cfg.simulate(save_path=task.get("save_path"))
            row.update(run_metrics(res))
        except Diverged as exc:
            row.update(status="diverged", message=" ".join(str(exc).split()), t_end=getattr(exc, "t", np.nan))
        except Exception as exc:  # noqa: BLE001  (a failed run is a row, not the end of the sweep)
            row.update(status="failed", message=f"{type(exc).__name__}: {' '.join(str(exc).split())}")
    row["warnings"] = " | ".join(dict.fromkeys(" ".join(str(w.message).split()) for w in caught))
    row["elapsed_s"] = time.perf_counter() - t0
    return row


# ============================================================================ the dataset
def _schema(spec: SweepSpec):
    """The columns of a row (the same in every part file, so the dataset reads as one table)."""
    import pyarrow as pa

    fields = [pa.field(n, getattr(pa, t)()) for n, t in _FIXED] + [pa.field(m, pa.float64()) for m in METRICS]
    names = []
    for key, value in _flat_inputs(spec.inputs(0)).items():
        names.append(pa.field(key, pa.string() if isinstance(value, str) else pa.float64()))
    return pa.schema(fields + names)


def _flat_inputs(inputs: dict) -> dict:
    """``{key path: value}`` as columns ``in.<path>`` (a vector: ``in.<path>[j]``); tables as JSON text."""
    out = {}
    for path, value in inputs.items():
        if isinstance(value, list) and all(isinstance(x, (int, float)) and not isinstance(x, bool) for x in value):
            out.update({f"in.{path}[{j}]": float(x) for j, x in enumerate(value)})
        elif isinstance(value, (int, float)) and not isinstance(value, bool):
            out[f"in.{path}"] = float(value)
        elif isinstance(value, str):
            out[f"in.{path}"] = value
        else:
            out[f"in.{path}"] = json.dumps(value, sort_keys=True)
    return out


def read_rows(out, *, columns=None) -> dict:
    """The rows of ``DIR/runs.parquet`` as ``{column: numpy array}`` (pyarrow only; pandas:
    ``pandas.read_parquet(DIR / "runs.parquet")``), sorted by sample and scheme."""
    import pyarrow.dataset as ds

    path = Path(out) / RUNS_DIR
    if not path.is_dir() or not any(path.glob("*.parquet")):
        return {}
    table = ds.dataset(path, format="parquet").to_table(columns=columns)
    if table.num_rows == 0:
        return {}
    table = table.sort_by([("sample", "ascending"), ("scheme", "ascending")]) if "sample" in table.column_names else table
    return {name: table.column(name).to_numpy(zero_copy_only=False) for name in table.column_names}


class RunStore:
    """The Parquet dataset of a sweep's rows: which runs are done, and appending more."""

    def __init__(self, out: Path, spec: SweepSpec, *, flush_rows: int = 256, flush_s: float = 15.0):
        self.dir = out / RUNS_DIR
        self.spec, self.schema = spec, _schema(spec)
        self.flush_rows, self.flush_s = flush_rows, flush_s
        self.buffer: list[dict] = []
        self.last = time.monotonic()
        self.dir.mkdir(parents=True, exist_ok=True)

    def done(self) -> set:
        """(sample, scheme) of every row already written."""
        rows = read_rows(self.dir.parent, columns=["sample", "scheme"])
        if not rows:
            return set()
        return set(zip(rows.get("sample", []).tolist(), rows.get("scheme", []).tolist()))

    def add(self, row: dict) -> None:
        self.buffer.append(row)
        if len(self.buffer) >= self.flush_rows or time.monotonic() - self.last >= self.flush_s:
            self.flush()

    def flush(self) -> None:
        """Write the buffered rows as one part file (atomically: a part is whole or absent)."""
        import pyarrow as pa
        import pyarrow.parquet as pq

        from .files import write_atomic

        self.last = time.monotonic()
        if not self.buffer:
            return
        table = pa.Table.from_pylist(self.buffer, schema=self.schema)
        # named by the runs it holds: writing the same rows again (an interrupt between the
        # rename and clearing the buffer) replaces that part instead of adding a duplicate
        keys = ",".join(f"{r['sample']}:{r['scheme']}" for r in self.buffer)
        name = f"part-{hashlib.sha256(keys.encode()).hexdigest()[:20]}.parquet"
        write_atomic({self.dir / name: lambda f: pq.write_table(table, f)}, what="sweep rows")
        self.buffer = []


# ============================================================================ the sweep
@dataclass
class SweepOutcome:
    """What :func:`sweep` did: the folder, the runs of the sweep (samples × schemes), those
    already there, those computed now, and how many of those diverged or failed."""

    out: Path
    total: int
    skipped: int
    computed: int
    diverged: int
    failed: int
    dashboard: str | None
    spec: SweepSpec

    def rows(self, columns=None) -> dict:
        return read_rows(self.out, columns=columns)


def _check_folder(out: Path, spec: SweepSpec, force: bool) -> None:
    from .files import write_text_atomic

    meta = out / "sweep.json"
    if meta.exists():
        try:
            old = json.loads(meta.read_text())
        except (OSError, ValueError) as exc:
            raise MmacError(f"{meta}: not a readable sweep record ({exc})") from exc
        if old.get("fingerprint") != spec.fingerprint:
            if not force:
                raise MmacError(f"{out}: holds the rows of another sweep ({old.get('source')}, fingerprint "
                                f"{old.get('fingerprint')}; this one is {spec.fingerprint}): choose another --out, or "
                                "--force to discard them")
            for part in (out / RUNS_DIR).glob("*.parquet"):
                part.unlink()
    elif force:
        for part in (out / RUNS_DIR).glob("*.parquet"):
            part.unlink()
    elif any((out / RUNS_DIR).glob("*.parquet")):
        raise MmacError(f"{out / RUNS_DIR}: rows without a sweep.json; use --force to discard them")
    write_text_atomic(meta, json.dumps({"name": spec.name, "source": spec.source, "fingerprint": spec.fingerprint,
                                        "seed": spec.seed, "samples": spec.samples,
                                        "schemes": [s.name for s in spec.schemes]}, indent=2) + "\n")


def tasks(spec: SweepSpec, skip=frozenset(), *, keep_dir: Path | None = None):
    """The task dicts of the runs not in ``skip`` ((sample, scheme) pairs), sample by sample."""
    for k in range(spec.samples):
        inputs = None
        for scheme in spec.schemes:
            if (k, scheme.name) in skip:
                continue
            if inputs is None:
                inputs = _flat_inputs(spec.inputs(k))
            yield {"sample": k, "point": k // spec.draws, "draw": k % spec.draws, "scheme": scheme.name,
                   "inputs": inputs, "config": spec.config(k, scheme), "base_dir": spec.base_dir,
                   "save_path": None if keep_dir is None else str(keep_dir / f"sample{k:06d}_{scheme.name}")}


def _client(workers: int | None, scheduler: str | None, processes: bool):
    from dask.distributed import Client, LocalCluster

    if scheduler:
        try:
            return Client(scheduler, timeout="20s"), None
        except OSError as exc:
            raise MmacError(f"cannot reach the Dask scheduler at {scheduler} ({exc})") from exc
    n = workers or os.cpu_count() or 1
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # (a dashboard port in use: dask takes another one)
        try:
            cluster = LocalCluster(n_workers=n, threads_per_worker=1, processes=processes, dashboard_address=":0",
                                   silence_logs=40)
        except (RuntimeError, OSError) as exc:
            raise MmacError(f"cannot start a local Dask cluster of {n} worker(s) ({exc}); a script that calls "
                            "mmac.sweep() with processes needs the `if __name__ == \"__main__\":` guard") from exc
    return Client(cluster), cluster


def sweep(source, *, out, workers: int | None = None, scheduler: str | None = None, keep_results: bool = False,
          force: bool = False, progress=None, on_row=None, on_start=None, processes: bool = True) -> SweepOutcome:
    """Run the sweep ``source`` (a sweep file path, a dict of its tables, or a :class:`SweepSpec`)
    and append its rows to ``out/runs.parquet``; runs already there are not run again.

    ``workers``: processes of the LocalCluster (default: the CPU count); ``scheduler``: the
    address of an existing cluster instead (its workers need mmac installed, and
    ``keep_results`` a folder they share). ``progress(done, failed, total)`` after every
    run; ``on_row(row)`` with every row (an exception from it stops the sweep, keeping
    the rows so far); ``on_start(dashboard_link)`` once the cluster is up.
    """
    from .files import OutputLock, prepare_output_dir

    spec = source if isinstance(source, SweepSpec) else (parse_sweep(source) if isinstance(source, dict) else load_sweep(source))
    out = Path(out)
    prepare_output_dir(out)
    with OutputLock(out, command=f"mmac sweep {spec.source}"):
        _check_folder(out, spec, force)
        store = RunStore(out, spec)
        done = store.done()
        total = spec.samples * len(spec.schemes)
        todo = list(tasks(spec, done, keep_dir=(out / RESULTS_DIR) if keep_results else None))
        if keep_results:
            (out / RESULTS_DIR).mkdir(exist_ok=True)
        outcome = SweepOutcome(out, total, len(done), 0, 0, 0, None, spec)
        if progress is not None:
            progress(len(done), 0, total)
        if not todo:
            return outcome
        client, cluster = _client(workers, scheduler, processes)
        futures = []
        try:
            outcome.dashboard = getattr(client, "dashboard_link", None)
            if on_start is not None:
                on_start(outcome.dashboard)
            from dask.distributed import as_completed

            keys = [f"mmac-sweep-{spec.fingerprint}-{t['sample']}-{t['scheme']}-{secrets.token_hex(3)}" for t in todo]
            futures = client.map(run_task, todo, key=keys, pure=False)
            for fut in as_completed(futures):
                try:
                    row = fut.result()
                except Exception as exc:  # the cluster's failure (e.g. a worker killed too often), not the run's
                    raise MmacError(f"the Dask cluster could not run {fut.key}: {type(exc).__name__}: {exc}; the "
                                    f"{outcome.computed} row(s) finished are kept in {store.dir}: run the sweep again "
                                    "to compute the rest") from exc
                store.add(row)
                outcome.computed += 1
                outcome.diverged += row["status"] == "diverged"
                outcome.failed += row["status"] == "failed"
                if progress is not None:
                    progress(len(done) + outcome.computed, outcome.diverged + outcome.failed, total)
                if on_row is not None:
                    on_row(row)
                fut.release()
        finally:
            store.flush()  # every finished row is kept, also on Ctrl-C or an error
            if futures:
                client.cancel(futures)
            client.close()
            if cluster is not None:
                cluster.close()
        return outcome
