"""Sweep files: a base run configuration plus the quantities that vary (``mmac sweep``; docs/sweeps.md).

A sweep is a set of *samples*, each run under every *scheme* (the runs that are
compared pairwise, sample by sample). Sample k is grid point ``k // draws``, draw
``k % draws``: the grid point fixes the ``[grid]`` values, and the draw's random
values come from ``numpy.random.SeedSequence([seed, k, crc32(path)])`` — they depend
only on the sweep's seed, k and the key path they set, not on the other keys, on the
order of execution or on the machine. A sample's run configuration is a plain dict
(the run-config tables of docs/config.md): it is what crosses to a worker, which
builds the robot and the controller from it with :func:`mmac.config.parse_config`.

    name = "thesis_case_I_mc"           # the output's name (default: the file's stem)
    base = "../thesis_2link.toml"       # a run config file, relative to this file; or a [base] table inline
    seed = 2026                         # integer >= 0
    draws = 100                         # random draws per grid point (default 1)
    t_final = 20.0                      # optional overrides of the base's horizon and period
    dt = 1e-3

    [grid]                              # every combination is a grid point (optional)
    "switching.T_min" = [0.25, 0.5, 1.0]
    "models[*].s_hat" = [[0, 0], [1, 1]]  # [*]: the same value for every model

    [random]                            # one draw per sample and key path (optional)
    "models[*].theta" = {scale = [0.5, 1.5]}                    # θ* · U(0.5, 1.5), entry by entry
    "models[*].theta_D" = {scale = [0.5, 1.5], clip = "bounds"} # ... then clipped into bounds.theta_D
    "plant.payload.mass" = {uniform = [0.5, 2.0]}

    [schemes.single]                    # the compared runs of every sample (default: one, "run")
    models = [0]                        # keep these models (indices in file order, from 0)
    [schemes.multiple]
    set = {"switching.T_min" = 0.5}     # overrides (key paths) of this scheme only
"""

from __future__ import annotations

import copy
import dataclasses
import hashlib
import itertools
import json
import re
import warnings
import zlib
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from .config_values import read_toml
from .errors import ConfigurationError, MmacError, unknown_name

__all__ = ["Distribution", "Scheme", "SweepSpec", "load_sweep", "parse_sweep", "set_path"]

TOP_KEYS = ("name", "base", "seed", "draws", "t_final", "dt", "grid", "random", "schemes")
SCHEME_KEYS = ("models", "set")
DISTRIBUTIONS = ("uniform", "loguniform", "scale", "within", "choice")
MODIFIERS = ("clip",)
ESTIMATES = ("theta", "theta_D", "theta_C")
MAX_SAMPLES = 1_000_000
_SEGMENT = re.compile(r"^([A-Za-z_][A-Za-z0-9_]*)((?:\[(?:\d+|\*)\])*)$")
_INDEX = re.compile(r"\[(\d+|\*)\]")
_NAME = re.compile(r"^[A-Za-z0-9_-]+$")


# ============================================================================ key paths
def parse_path(path: str, where: str) -> list:
    """``"models[0].gains.K0"`` -> ``["models", 0, "gains", "K0"]`` (``"*"`` for ``[*]``)."""
    if not isinstance(path, str) or not path:
        raise ConfigurationError(f"{where}: a key path must be a non-empty string like \"switching.T_min\", got {path!r}")
    out: list = []
    for seg in path.split("."):
        m = _SEGMENT.match(seg)
        if m is None:
            raise ConfigurationError(f"{where}: {path!r} is not a key path (segments are names, each optionally "
                                     "followed by [i] or [*], joined by '.')")
        out.append(m.group(1))
        out += [i if i == "*" else int(i) for i in _INDEX.findall(m.group(2))]
    return out


def set_path(data: dict, parts: list, value, where: str) -> None:
    """Set ``value`` at the key path ``parts`` of the config dict ``data``, creating tables on
    the way; an index must name an existing entry of an array (e.g. ``models[3]`` of three models)."""
    node = data
    for i, key in enumerate(parts):
        last = i == len(parts) - 1
        if isinstance(key, int):
            if not isinstance(node, list):
                raise ConfigurationError(f"{where}: index [{key}] needs an array at {path_text(parts[:i]) or 'the top'}, "
                                         f"which is {'a table' if isinstance(node, dict) else repr(node)} in the base "
                                         "configuration")
            if key >= len(node):
                size = len(node)
                raise ConfigurationError(f"{where}: index [{key}] is beyond the {size} entr{'y' if size == 1 else 'ies'} "
                                         "of that array in the base configuration")
            if last:
                node[key] = value
            else:
                node = node[key]
            continue
        if not isinstance(node, dict):
            raise ConfigurationError(f"{where}: {key!r} is set inside a value that is not a table")
        if last:
            node[key] = value
        else:
            nxt = node.get(key)
            if nxt is None:
                nxt = node[key] = [] if isinstance(parts[i + 1], int) else {}
            node = nxt


def expand(parts: list, data: dict, where: str) -> list[list]:
    """The key paths that ``parts`` stands for: each ``[*]`` becomes every index of its array in ``data``."""
    if "*" not in parts:
        return [parts]
    i = parts.index("*")
    node = data
    for key in parts[:i]:  # (a name looks into a table, an index into an array)
        if isinstance(key, int):
            node = node[key] if isinstance(node, list) and key < len(node) else None
        else:
            node = node.get(key) if isinstance(node, dict) else None
    if not isinstance(node, list):
        raise ConfigurationError(f"{where}: [*] needs an array in the base configuration at {'.'.join(map(str, parts[:i]))}")
    return [q for k in range(len(node)) for q in expand(parts[:i] + [k] + parts[i + 1:], data, where)]


def path_text(parts: list) -> str:
    text = ""
    for p in parts:
        text += f"[{p}]" if isinstance(p, int) else (f".{p}" if text else p)
    return text


# ============================================================================ values
def _numbers(value, where: str) -> np.ndarray:
    try:
        arr = np.asarray(value, dtype=float)
    except (TypeError, ValueError) as exc:
        raise ConfigurationError(f"{where}: expected numbers, got {value!r}") from exc
    if arr.ndim > 1 or not np.all(np.isfinite(arr)):
        raise ConfigurationError(f"{where}: expected a finite number or a list of them, got {value!r}")
    return arr


def plain(value):
    """A drawn value as TOML-like data: a float, a list of floats, or as given (strings, tables)."""
    if isinstance(value, np.ndarray):
        return float(value) if value.ndim == 0 else [float(x) for x in value]
    if isinstance(value, (np.floating, np.integer)):
        return float(value)
    return value


@dataclass(frozen=True)
class Distribution:
    """One ``[random]`` entry: ``kind`` (uniform, loguniform, scale, within, choice), its
    arguments and ``clip`` ("bounds" or None)."""

    path: str
    parts: tuple
    kind: str
    args: object
    clip: str | None

    def draw(self, rng: np.random.Generator, truth: dict):
        """One value; ``truth`` holds θ*, θ_D*, θ_C* and the θ_D box of the base configuration."""
        if self.kind == "choice":
            return copy.deepcopy(self.args[int(rng.integers(len(self.args)))])
        estimate = self.parts[-1]
        if self.kind == "scale":
            a, b = self.args
            value = truth[estimate] * rng.uniform(a, b, size=truth[estimate].shape)
        elif self.kind == "within":
            lo, hi = truth["bounds"]
            value = rng.uniform(lo, hi)
        else:
            lo, hi = np.broadcast_arrays(*self.args)
            value = np.exp(rng.uniform(np.log(lo), np.log(hi))) if self.kind == "loguniform" else rng.uniform(lo, hi)
        if self.clip == "bounds":
            lo, hi = truth["bounds"]
            value = np.clip(value, lo, hi)
        return plain(value)


def _distribution(path: str, parts: list, table, where: str) -> Distribution:
    if not isinstance(table, dict):
        raise ConfigurationError(f"{where}: expected a table like {{uniform = [lo, hi]}}, got {table!r}")
    kinds = [k for k in table if k in DISTRIBUTIONS]
    for k in table:
        if k not in DISTRIBUTIONS + MODIFIERS:
            raise ConfigurationError(f"{where}: {unknown_name('key', k, DISTRIBUTIONS + MODIFIERS)}")
    if len(kinds) != 1:
        raise ConfigurationError(f"{where}: give exactly one of {', '.join(DISTRIBUTIONS)} (got {', '.join(kinds) or 'none'})")
    kind, args = kinds[0], table[kinds[0]]
    clip = table.get("clip")
    estimate = parts[-1] if len(parts) == 3 and parts[0] == "models" and isinstance(parts[1], (int, str)) else None
    needs_estimate = kind in ("scale", "within") or clip is not None
    if needs_estimate and estimate not in ESTIMATES:
        raise ConfigurationError(f"{where}: {kind if kind in ('scale', 'within') else 'clip'} applies to a model's "
                                 f"initial estimate (models[i].theta, theta_D, theta_C), not to {path!r}")
    if (kind == "within" or clip is not None) and estimate != "theta_D":
        raise ConfigurationError(f"{where}: the box of 'within' and 'clip' is bounds.theta_D: it applies to models[i].theta_D only")
    if clip not in (None, "bounds"):
        raise ConfigurationError(f"{where}.clip: expected \"bounds\", got {clip!r}")
    if kind == "within":
        if args != "bounds":
            raise ConfigurationError(f"{where}.within: expected \"bounds\", got {args!r}")
    elif kind == "choice":
        if not isinstance(args, list) or not args:
            raise ConfigurationError(f"{where}.choice: expected a non-empty list of values, got {args!r}")
    else:
        if not isinstance(args, list) or len(args) != 2:
            raise ConfigurationError(f"{where}.{kind}: expected [low, high], got {args!r}")
        lo, hi = (_numbers(a, f"{where}.{kind}") for a in args)
        try:
            lo, hi = np.broadcast_arrays(lo, hi)
        except ValueError:
            raise ConfigurationError(f"{where}.{kind}: low and high have different sizes ({lo.size} and {hi.size})") from None
        if np.any(lo > hi):
            raise ConfigurationError(f"{where}.{kind}: low > high")
        if kind != "loguniform" and not np.all(np.isfinite(hi - lo)):  # (numpy's uniform raises OverflowError)
            raise ConfigurationError(f"{where}.{kind}: high − low is beyond the range of a float (about 1.8e308)")
        if kind in ("loguniform", "scale") and np.any(lo <= 0) and kind == "loguniform":
            raise ConfigurationError(f"{where}.loguniform: the bounds must be > 0")
        if kind == "scale" and (lo.ndim or hi.ndim):
            raise ConfigurationError(f"{where}.scale: expected two numbers [a, b] (factors on every entry)")
        args = (float(lo), float(hi)) if kind == "scale" else (lo, hi)
    return Distribution(path, tuple(parts), kind, args, clip)


# ============================================================================ the sweep
@dataclass(frozen=True)
class Scheme:
    """One compared run of every sample: the models kept (indices, None: all) and key-path overrides."""

    name: str
    models: tuple | None = None
    overrides: tuple = ()


@dataclass(frozen=True, eq=False)
class SweepSpec:
    """A validated sweep (see the module doc). ``base`` is the base run-config dict (with the
    sweep's ``t_final``/``dt`` applied), ``base_dir`` resolves its relative paths."""

    name: str
    source: str
    base: dict
    base_dir: str
    seed: int
    draws: int
    grid: tuple  # ((path text, parts, values), ...)
    random: tuple  # (Distribution, ...), [*] expanded
    schemes: tuple  # (Scheme, ...)
    truth: dict = field(repr=False)

    @property
    def points(self) -> int:
        return int(np.prod([len(v) for _, _, v in self.grid])) if self.grid else 1

    @property
    def samples(self) -> int:
        return self.points * self.draws

    @property
    def fingerprint(self) -> str:
        """A hash of everything that decides the rows' inputs (not the name): a folder holds one sweep.
        Without a grid, sample k does not depend on ``draws``: more draws extend the same sweep."""
        desc = {"base": self.base, "seed": self.seed, "draws": self.draws if self.grid else None,
                "grid": [(p, v) for p, _, v in self.grid],
                "random": [(d.path, d.kind, d.args if d.kind in ("choice", "within") else [np.asarray(a).tolist() for a in d.args],
                            d.clip) for d in self.random],
                "schemes": [(s.name, s.models, s.overrides) for s in self.schemes]}
        return hashlib.sha256(json.dumps(desc, sort_keys=True, default=str).encode()).hexdigest()[:16]

    def inputs(self, k: int) -> dict:
        """Sample k's varying values, ``{key path: value}``: its grid point's, then its draws."""
        if not 0 <= k < self.samples:
            raise MmacError(f"sample {k} is outside the sweep's {self.samples} samples")
        point = k // self.draws
        out = {}
        for path, _, values in reversed(self.grid):  # the last axis varies fastest
            point, i = divmod(point, len(values))
            out[path] = values[i]
        out = dict(reversed(list(out.items())))
        for d in self.random:
            rng = np.random.default_rng(np.random.SeedSequence([self.seed, k, zlib.crc32(d.path.encode())]))
            out[d.path] = d.draw(rng, self.truth)
        return out

    def config(self, k: int, scheme: Scheme) -> dict:
        """The run-config dict of sample k under ``scheme`` (what a worker builds the run from)."""
        data = copy.deepcopy(self.base)
        parts = {p: (q, f"{self.source}: grid.{p}") for p, q, _ in self.grid}
        parts |= {d.path: (list(d.parts), f"{self.source}: random.{d.path}") for d in self.random}
        for path, value in self.inputs(k).items():
            target, where = parts[path]
            for target in expand(list(target), data, where):
                set_path(data, target, copy.deepcopy(value), where)
        if scheme.models is not None:  # (a [grid] or [random] entry may have changed the base's models)
            models, where = data.get("models"), f"{self.source}: schemes.{scheme.name}.models"
            if not isinstance(models, list):
                raise ConfigurationError(f"{where}: keeps models {list(scheme.models)}, but sample {k} has no array of "
                                         f"[[models]] (models = {models!r})")
            if max(scheme.models) >= len(models):
                raise ConfigurationError(f"{where}: keeps model {max(scheme.models)}, beyond the {len(models)} [[models]] "
                                         f"of sample {k}")
            data["models"] = [models[i] for i in scheme.models]
        for path, value in scheme.overrides:
            set_path(data, parse_path(path, path), copy.deepcopy(value), f"{self.source}: schemes.{scheme.name}.set.{path}")
        data["name"] = f"sample{k:06d}_{scheme.name}"
        return data


def load_sweep(path) -> SweepSpec:
    """Read and validate the sweep file at ``path`` (see the module doc); a
    :class:`~mmac.errors.ConfigurationError` names the file and the key at fault."""
    path = Path(path)
    data = read_toml(path, "sweep")
    return parse_sweep(data, base_dir=path.resolve().parent, source=str(path),
                       default_name=re.sub(r"[^A-Za-z0-9_-]", "_", path.stem))


def _integer(data: dict, key: str, default, source: str, *, low: int) -> int:
    value = data.get(key, default)
    if isinstance(value, bool) or not isinstance(value, int) or value < low:
        raise ConfigurationError(f"{source}: {key}: expected an integer ≥ {low}, got {value!r}")
    return value


def parse_sweep(data: dict, *, base_dir=".", source: str = "<sweep>", default_name: str = "sweep") -> SweepSpec:
    """Validate a sweep already read into a dict and resolve its base configuration.

    The base is built once here (:func:`mmac.config.parse_config`), and so is sample 0
    under every scheme: a mistake in the base, a key path or an override is reported
    before any worker starts.
    """
    from .config import parse_config

    reuse = {}  # (the robot and parametrization built once for the base and every scheme's sample: one certificate)

    if not isinstance(data, dict):
        raise ConfigurationError(f"{source}: a sweep is a table")
    for key in data:
        if key not in TOP_KEYS:
            raise ConfigurationError(f"{source}: {unknown_name('key', key, TOP_KEYS)}")
    name = data.get("name", default_name)
    if not isinstance(name, str) or not _NAME.match(name):
        raise ConfigurationError(f"{source}: name: letters, digits, '_' and '-' only, got {name!r}")
    seed = _integer(data, "seed", None, source, low=0) if "seed" in data else None
    if seed is None:
        raise ConfigurationError(f"{source}: seed: required (an integer ≥ 0: every draw follows from it)")
    draws = _integer(data, "draws", 1, source, low=1)
    base_dir = Path(base_dir)
    if "base" not in data:
        raise ConfigurationError(f"{source}: base: required (a run config file, or a [base] table)")
    base, base_source = data["base"], f"{source}: base"
    if isinstance(base, str):
        if not base or "\x00" in base:
            raise ConfigurationError(f"{base_source}: expected the path of a run config file, got {base!r}")
        base_path = (base_dir / base).resolve()
        try:
            base = read_toml(base_path, "config")
        except ConfigurationError as exc:
            raise ConfigurationError(f"{base_source}: {exc}") from exc
        base_dir, base_source = base_path.parent, f"{base_source} {base_path}"
    elif not isinstance(base, dict):
        raise ConfigurationError(f"{base_source}: expected a file path or a table, got {base!r}")
    base = copy.deepcopy(base)
    for key in ("t_final", "dt"):
        if key in data:
            base[key] = data[key]
    cfg = parse_config(base, base_dir=base_dir, source=base_source, reuse=reuse)
    par = cfg.par
    truth = {"theta": np.asarray(par.theta, float), "theta_D": np.asarray(par.theta_D, float),
             "theta_C": np.asarray(par.theta_C, float), "bounds": cfg.theta_D_bounds}

    grid_t = data.get("grid", {})
    if not isinstance(grid_t, dict):
        raise ConfigurationError(f"{source}: grid: expected a table of key path = [values]")
    grid = []
    for path, values in grid_t.items():
        where = f"{source}: grid.{path}"
        parts = parse_path(path, where)
        expand(parts, base, where)  # ([*]: the value is set at every index, e.g. every model's s_hat)
        if not isinstance(values, list) or not values:
            raise ConfigurationError(f"{where}: expected a non-empty list of values")
        grid.append((path, parts, values))

    random_t = data.get("random", {})
    if not isinstance(random_t, dict):
        raise ConfigurationError(f"{source}: random: expected a table of key path = {{distribution}}")
    dists = []
    for path, table in random_t.items():
        where = f"{source}: random.{path}"
        for parts in expand(parse_path(path, where), base, where):
            d = _distribution(path_text(parts), parts, table, where)
            if (d.kind == "within" or d.clip) and truth["bounds"] is None:
                raise ConfigurationError(f"{where}: 'within'/'clip' need bounds.theta_D in the base configuration")
            dists.append(d)
    seen = [p for p, _, _ in grid] + [d.path for d in dists]
    dup = sorted({p for p in seen if seen.count(p) > 1})
    if dup:
        raise ConfigurationError(f"{source}: {', '.join(dup)} set by more than one entry of [grid] and [random]")

    schemes_t = data.get("schemes", {"run": {}})
    if not isinstance(schemes_t, dict) or not schemes_t:
        raise ConfigurationError(f"{source}: schemes: expected tables [schemes.NAME]")
    n_models = len(base.get("models", []))
    schemes = []
    for sname, st in schemes_t.items():
        where = f"{source}: schemes.{sname}"
        if not _NAME.match(sname):
            raise ConfigurationError(f"{where}: a scheme's name has letters, digits, '_' and '-' only")
        if not isinstance(st, dict):
            raise ConfigurationError(f"{where}: expected a table")
        for key in st:
            if key not in SCHEME_KEYS:
                raise ConfigurationError(f"{where}: {unknown_name('key', key, SCHEME_KEYS)}")
        models = st.get("models")
        if models is not None:
            if (not isinstance(models, list) or not models
                    or any(isinstance(i, bool) or not isinstance(i, int) or not 0 <= i < n_models for i in models)):
                raise ConfigurationError(f"{where}.models: expected a non-empty list of model indices in "
                                         f"[0, {n_models - 1}] (the base's [[models]], from 0), got {models!r}")
            models = tuple(models)
        overrides = st.get("set", {})
        if not isinstance(overrides, dict):
            raise ConfigurationError(f"{where}.set: expected a table of key path = value")
        for p in overrides:
            parse_path(p, f"{where}.set")
        schemes.append(Scheme(sname, models, tuple(overrides.items())))

    spec = SweepSpec(name, source, base, str(base_dir), seed, draws, tuple(grid), tuple(dists), tuple(schemes), truth)
    if spec.samples > MAX_SAMPLES:
        raise ConfigurationError(f"{source}: {spec.samples} samples (grid points × draws): more than {MAX_SAMPLES}")
    for point in range(spec.points):  # every grid value is checked once, on the point's first draw
        if point > 0 and spec.points > 64:
            break
        for scheme in schemes:
            k = point * draws
            with warnings.catch_warnings():  # (the base's warnings were given above; a worker records its own)
                warnings.simplefilter("ignore")
                parse_config(spec.config(k, scheme), base_dir=base_dir, source=f"{source}: sample {k} ({scheme.name})",
                             reuse=reuse)
    return spec


def with_draws(spec: SweepSpec, draws: int) -> SweepSpec:
    """The sweep with ``draws`` draws per grid point (the first ``draws`` of each, same inputs)."""
    if isinstance(draws, bool) or not isinstance(draws, int) or draws < 1:
        raise ConfigurationError(f"draws: expected an integer ≥ 1, got {draws!r}")
    if spec.points * draws > MAX_SAMPLES:
        raise ConfigurationError(f"draws: {draws} draws of each of the {spec.points} grid point(s) are "
                                 f"{spec.points * draws} samples, more than {MAX_SAMPLES}")
    return dataclasses.replace(spec, draws=draws)


def grid_points(spec: SweepSpec) -> list[dict]:
    """The grid values of every point, in point order."""
    axes = [[(p, v) for v in values] for p, _, values in spec.grid]
    return [dict(c) for c in itertools.product(*axes)] if axes else [{}]
