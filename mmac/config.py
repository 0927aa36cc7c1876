"""Run configurations: one closed-loop run of any arm, described in a TOML file (``mmac run``).

A configuration names the arm (the controller's model), how it is parametrized, the
plant (the arm as it really is: the model plus payloads or scaled parameters), the
desired trajectory, the N adaptive models (4.1) with their initial estimates and
gains, the projection boxes (3.34)–(3.36), the switching settings (4.16)–(4.17), and
the horizon. Every key is checked: an unknown key is an error naming the key, where
it is (``models[1].gains.K0x``; ``models[i]`` counts from 0 in file order) and the
nearest valid key; a value of the wrong shape is named with the expected and the
actual shape; a missing required key is named. Every mistake found is reported at
once, in one error (the parts that depend on a wrong one are not checked). A file is
at most 1 MiB, with tables and arrays nested at most 32 deep, strings of at most 4096
characters and arithmetic strings of at most 200 (:mod:`mmac.config_values`).

    name = "case_I"                     # optional: the run's file names (default: the file's stem)
    t_final = 20.0                      # required, s
    dt = 1e-3                           # control period and RK4 step, s (default 1e-3)
    method = "rk4"                      # or "sampled" (see mmac.simulation); substeps = 1
    # integrator = "rk4"                # sampled only: how update() advances the state (default "ab2"; mmac.Controller.integrator)
    # max_substeps = 16                 # with integrator = "rk4": the most substeps of a stiff tick (1: never split)

    [arm]
    robot = "thesis_2link"              # a robot name (`mmac robots`) or a URDF path, relative to this file
    locked_joints = []

    [parametrization]
    preset = "default"                  # "default" (numeric base parameters) or "thesis" ((3.46)-(3.49), 2-link)
    known = ["link1"]                   # link parameters or whole links at their URDF values (default only)
    payload = {link = "wrist_3_link", grasp = [0, 0, 0.1]}  # adapt a payload held there (mmac.payload), the arm known
    zero = []
    # inertial / gravity / D / C = {theta1 = {"link1.Izz" = 1.0, ...}, ...}: declared combinations

    [initial]
    q = ["pi/6", "pi/3"]                # default: q_d(0)
    dq = ["pi/4", "pi/4"]               # default: zeros

    [trajectory]
    kind = "set-point"                  # "set-point" (q_d), "sinusoid" (offset, amplitude, omega, phase),
    q_d = ["pi", "pi/2"]                # or "minimum-jerk" (q_start = initial q, q_goal, duration, t0 = 0)

    [gains]                             # shared: Lambda of (3.1); defaults of every model's gains
    Lambda = 1.0
    K0 = 1.0                            # scalar, diagonal list, matrix, or "30*diag(D(q0))"
    Lambda1 = 0.8
    Gamma = 10.0
    Gamma_D = 0.1
    Gamma_C = 0.1

    [switching]
    lam = 0.5                           # λ of the cost (4.16)
    T_min = 0.5                         # dwell time, s
    eps0 = 0.0                          # no switching once every J ≤ eps0 (0: never stops)

    [bounds.theta_D]                    # also [bounds.theta], [bounds.theta_C] (optional)
    lower = [0.28, 0.0125, 0.0085]      # or center = "true", relative = 0.2, absolute = 1e-3
    upper = [0.55, 0.0410, 0.0125]      # or hull = "models" (of the models' initial estimates), relative, absolute
    # or payload = {mass = [0.5, 4], com = [0, 0, 0], inertia = [2e-3, 3e-3]}: hypotheses (mmac.payload.payload_box)

    [[models]]                          # one table per model, in order (model 1 first)
    label = "light"                     # optional: its name in messages and figures
    theta = [0.3, 0.01, 0.01, 10, 1]    # numbers, "true" (the default), "true*0.8", or {random = {seed = 1, within = "bounds"}}
    theta_D = "true*1.2"                # ({random = {seed = 1, scale = [0.5, 1.5]}}: true × uniform factors)
    theta_C = {random = {seed = 3, within = "bounds"}}
    s_hat = [1.0, 1.0]                  # ŝ(0) (default zeros)
    payload = {mass = 1.0, com = [0, 0, 0.1]}  # optional: "true" means the arm carrying this guessed payload
    gains = {K0 = 2.0}                  # optional: overrides of [gains] for this model
    grid = {theta = ["true*0.8", "true"], Gamma = [1, 10]}  # optional: this table is the product of the lists
                                        # (4 models, labelled "theta=true*0.8, Gamma=1", ...; mmac.model_grid)

    [plant]                             # optional: how the simulated arm differs from the model
    payload = {mass = 1.8, com = [0, 0, 0.2], inertia = 0.001, link = "wrist_3_link"}  # or a list of them
    scale = {"wrist_3_link" = 1.1}      # factors on link parameters ("link.m") or whole links; or one number

Numbers may be written as arithmetic strings in ``pi`` ("pi/3", "-pi/2 + 0.1").
"true" estimates and bound centres are the parameters of the model's URDF (with a
model's ``payload`` guess, of the URDF arm carrying it), not the plant's.
"""

from __future__ import annotations

import re
import warnings
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from .config_estimates import BOX_KEYS, ESTIMATES, EstimateTables, is_hull
from .config_plant import PLANT_KEYS, plant_options, with_payloads
from .config_values import (
    Table,
    check_limits,
    combined,
    number,
    read_toml,
    vector,
)
from .control import AdaptiveModel, Controller, registry
from .control.base import INTEGRATORS, MAX_SUBSTEPS
from .control.registry import BuildSpec
from .errors import ConfigurationError, MmacError, ParametrizationError
from .model_grid import expand_table
from .parametrization import Parametrization, parametrize
from .plant import scaled
from .robot import Robot, load_robot
from .simulation import METHODS, check_horizon
from .trajectories import MinimumJerk, SetPoint, Sinusoid

__all__ = ["RunConfig", "load_config", "parse_config"]

TRAJECTORIES = ("set-point", "sinusoid", "minimum-jerk")
PRESETS = ("default", "thesis")
GAIN_KEYS = ("K0", "Lambda1", "Gamma", "Gamma_D", "Gamma_C")
#: the keys of a [[models]] table, and of its grid (mmac.model_grid: the product of its lists)
MODEL_KEYS = ("label", "theta", "theta_D", "theta_C", "s_hat", "payload", "gains", "grid")
GRID_KEYS = ("theta", "theta_D", "theta_C", "s_hat", "payload", *GAIN_KEYS)  # ESTIMATES, then the rest

_TOP = ("name", "t_final", "dt", "method", "substeps", "integrator", "max_substeps", "arm", "parametrization", "initial",
        "trajectory", "gains", "switching", "bounds", "models", "plant", "controller")
_TRAJECTORY_KEYS = {
    "set-point": ("kind", "q_d"),
    "sinusoid": ("kind", "offset", "amplitude", "omega", "phase"),
    "minimum-jerk": ("kind", "q_start", "q_goal", "duration", "t0"),
}
_PAR_KEYS = ("preset", "known", "zero", "inertial", "gravity", "D", "C", "payload", "friction", "friction_eps")


@dataclass(frozen=True, eq=False)
class RunConfig:
    """A validated run: everything :func:`mmac.simulate` needs, built from a configuration.

    robot: the controller's model (the URDF);  plant: the simulated arm (may differ).
    par: the parametrization;  controller: the :class:`~mmac.Controller` of the
    ``[controller] kind`` (default the N-model :class:`~mmac.AdaptiveController`), its
    trajectory bound;  q0, dq0: (nv,) initial plant state.
    truth: (θ*, θ_D*, θ_C*) of the plant, or None when the plant lies outside the
    parametrization (e.g. a payload on a link declared known).
    theta_D_bounds: (lower, upper), each (m_D,), or None (no projection).
    labels: one name per model (its ``label`` key, else "model i").
    """

    source: str
    name: str
    robot: Robot
    plant: Robot
    par: Parametrization
    controller: Controller
    q0: np.ndarray
    dq0: np.ndarray
    t_final: float
    dt: float
    method: str
    substeps: int
    truth: tuple | None
    theta_D_bounds: tuple | None
    labels: tuple[str, ...]
    plant_options: dict = field(default_factory=dict)

    def plant_summary(self) -> str:
        """One phrase on the plant for the run's summary line: "plant = model" or "plant
        differs from the model", then what [plant] adds while it runs."""
        o = self.plant_options
        extras = [f"{len(o['events'])} event(s) at t = {', '.join(f'{e.t:g}' for e in o['events'])} s"] if o.get("events") else []
        extras += [k for k in ("friction", "noise") if o.get(k) is not None]
        extras += [f"delay {o['delay']} tick(s)"] if o.get("delay") else []
        extras += [f"engine {o['plant']}"] if o.get("plant") else []
        extras += ["torque saturated at the URDF's effort limits"] if o.get("saturate") else []
        same = "plant = model" if self.plant is self.robot else "plant differs from the model"
        return same + (f" ({', '.join(extras)})" if extras else "")

    @property
    def trajectory(self):
        return self.controller.trajectory

    def simulate(self, *, save_path=None, progress=None):
        """Run it: :func:`mmac.simulate` on the plant, saved at ``save_path`` (``.npz`` + ``.json``,
        also a partial result if it fails) when given; ``progress(t, t_final)`` optional."""
        from .simulation import simulate

        result = simulate(self.plant, self.controller, self.controller.trajectory, self.q0, self.dq0, t_final=self.t_final,
                          dt=self.dt, method=self.method, substeps=self.substeps, save_path=save_path, progress=progress,
                          **self.plant_options)
        result.info.update(config=self.source, name=self.name, models=list(self.labels))
        if save_path is not None:  # again, with the run's name and model labels in the .json
            result.save(save_path)
        return result


# ============================================================================ loading
def load_config(path, *, t_final: float | None = None, dt: float | None = None, certify: bool | None = None) -> RunConfig:
    """Read and validate the TOML run configuration at ``path`` (see the module doc).

    ``t_final`` and ``dt`` override the file's values (e.g. a short test run); ``certify``
    the ``[controller] certify`` of a kind that reads it (``mmac check-bounds`` builds with
    False, to report on a box that fails Assumption 3.1 instead of refusing it).

    Raises:
        ConfigurationError: a missing file, invalid TOML, an unknown or missing key, or
            an invalid value, with the file and the key's path in the message;
            :class:`~mmac.errors.ShapeError` for a value of the wrong shape.
    """
    path = Path(path)
    data = read_toml(path, "config")
    controller = data.get("controller", {})
    if certify is not None and isinstance(controller, dict):
        name = controller.get("kind", registry.DEFAULT)
        if isinstance(name, str) and name in registry.kinds() and "certify" in registry.kinds()[name].options:
            data["controller"] = {**controller, "certify": certify}
    return parse_config(data, base_dir=path.resolve().parent, source=str(path), default_name=re.sub(r"[^A-Za-z0-9_-]", "_", path.stem),
                        t_final=t_final, dt=dt)


def parse_config(data: dict, *, base_dir=".", source: str = "<config>", default_name: str = "run",
                 t_final: float | None = None, dt: float | None = None, reuse: dict | None = None) -> RunConfig:
    """Validate a configuration already read into a dict (the TOML's tables) and build the run.

    ``base_dir`` resolves a relative URDF path; ``source`` prefixes every error message.
    Every mistake found is reported at once: one error, whose message gives each one with
    its key path, and whose ``mistakes`` attribute lists them as errors.
    ``reuse``: a dict kept between calls in one process (``mmac sweep``'s per-worker cache):
    the robot and parametrization of an ``[arm]``, ``[parametrization]`` and ``[bounds]``
    already built are taken from it (and with them the cached certificate of the θ_D box),
    not built again. Neither is changed by a run (a plant with a payload or events is a new robot).
    """
    try:
        check_limits(data)
        return _Builder(data, Path(base_dir), source, reuse).build(default_name, t_final, dt)
    except MmacError as exc:
        if str(exc).startswith(f"{source}: "):
            raise
        try:  # the same type (ShapeError, URDFError, ...), the file named first
            new = type(exc)(f"{source}: {exc}")
        except TypeError:
            new = ConfigurationError(f"{source}: {exc}")
        new.mistakes = getattr(exc, "mistakes", [exc])
        raise new from exc


# ============================================================================ building
_FAILED = object()  # a part of the configuration that had a mistake (reported with the others)


class _Builder(EstimateTables):
    """Builds a :class:`RunConfig`, collecting every mistake it can find rather than stopping
    at the first: each independent part is checked on its own (:meth:`attempt`), and a part
    that depends on one with a mistake is skipped (its own errors would be consequences)."""

    def __init__(self, data: dict, base_dir: Path, source: str, reuse: dict | None = None):
        self.reuse = reuse
        self.errors: list[MmacError] = []
        self.top = Table(data, "", _TOP, sink=self.errors)
        self.base_dir = base_dir
        self.source = source

    def attempt(self, fn, *args, **kw):
        """``fn(*args, **kw)``, or :data:`_FAILED` with its error collected."""
        try:
            return fn(*args, **kw)
        except MmacError as exc:
            self.errors.append(exc)
            return _FAILED

    def reused(self, what: str, make, *parts):
        """``make()``, or what it built before for the same ``parts`` of the configuration (``reuse``)."""
        if self.reuse is None:
            return make()
        key = (what, repr(parts), str(self.base_dir))
        if key not in self.reuse:
            self.reuse[key] = make()
        return self.reuse[key]

    def failure(self) -> MmacError:
        return combined(self.errors)

    def check_tables(self) -> None:
        """The unknown keys of the tables whose keys do not depend on other values."""
        top, A = self.top, self.attempt
        for key, allowed in (("arm", ("robot", "locked_joints")), ("initial", ("q", "dq")),
                             ("parametrization", _PAR_KEYS),
                             ("gains", ("Lambda", *GAIN_KEYS)), ("switching", ("lam", "T_min", "eps0")),
                             ("plant", PLANT_KEYS)):
            if top.has(key):
                A(top.table, key, allowed)
        bounds = A(top.table, "bounds", ESTIMATES)
        if bounds is not _FAILED:
            for k in ESTIMATES:
                if bounds.has(k):
                    A(Table, bounds.get(k), bounds.where(k), BOX_KEYS)

    def build(self, default_name: str, t_final, dt) -> RunConfig:
        top, A, F = self.top, self.attempt, _FAILED
        self.check_tables()
        name = A(self.run_name, default_name)
        horizon = A(self.horizon, t_final, dt)
        method = A(top.string, "method", METHODS, default="rk4")
        substeps = A(self.substeps)
        integrator = A(self.integrator, method)
        max_substeps = A(self.max_substeps, integrator)
        sw = A(top.table, "switching", ("lam", "T_min", "eps0"), sink=[])  # (unknown keys: check_tables)
        switching = F
        if sw is not F:
            lam, T_min, eps0 = (A(sw.number, "lam", 0.5, nonnegative=True), A(sw.number, "T_min", 0.0, nonnegative=True),
                                A(sw.number, "eps0", 0.0, nonnegative=True))
            switching = F if F in (lam, T_min, eps0) else (lam, T_min, eps0)
        robot = A(self.reused, "arm", self.arm, top.get("arm"))
        kind_options = A(self.controller_kind)
        kind, options = (F, F) if kind_options is F else kind_options
        if kind is F or kind.needs_models or top.has("models"):
            models_raw = A(top.require, "models", "one [[models]] table per adaptive model")
        else:
            models_raw = []  # a kind without models (e.g. "nominal")
        needed = kind is F or kind.needs_models
        if isinstance(models_raw, dict):  # one [models] table (e.g. only [models.grid])
            models_raw = [models_raw]
        if models_raw is not F and (needed or models_raw != []) and (
                not isinstance(models_raw, list) or not models_raw or not all(isinstance(m, dict) for m in models_raw)):
            self.errors.append(ConfigurationError("models: expected one or more [[models]] tables"))
            models_raw = F
        model_tables = F
        entries = F if models_raw is F else A(self.model_entries, models_raw)
        if entries is not F:
            model_tables = [A(Table, m, path, MODEL_KEYS, context=f"{path} (model {i + 1})", sink=self.errors)
                            for i, (m, path) in enumerate(entries)]
            model_tables = F if F in model_tables else model_tables
        if robot is F:
            raise self.failure()
        nv = robot.nv
        par = A(self.reused, "parametrization", lambda: self.parametrization(robot), top.get("arm"),
                top.get("parametrization"), top.get("bounds"))
        traj_q = A(self.trajectory, nv)
        traj, q_first = (F, F) if traj_q is F else traj_q
        initial = A(top.table, "initial", ("q", "dq"), sink=[])
        q0 = dq0 = F
        if initial is not F:
            if initial.has("q"):
                q0 = A(vector, initial.get("q"), nv, initial.where("q"), names=robot.joint_names)
            elif q_first is None:
                self.errors.append(ConfigurationError("missing required key 'trajectory.q_start' (or 'initial.q'): "
                                                      "where the minimum-jerk motion starts"))
            else:
                q0 = q_first
            dq0 = (A(vector, initial.get("dq"), nv, initial.where("dq"), names=robot.joint_names) if initial.has("dq")
                   else np.zeros(nv))
        if traj is None and q0 is not F:  # minimum-jerk from the initial q
            traj = A(self.minimum_jerk, nv, q0)
        plant = A(self.plant, robot)
        running = F if F in (plant, horizon, method) else A(plant_options, self.top, plant, method=method, dt=horizon[1],
                                                            t_final=horizon[0])
        truth = None
        if par is not F and plant is not F:
            friction = running.get("friction") if isinstance(running, dict) else None  # θ_f* (docs/friction.md)
            try:
                truth = par.thetas_of(plant.dynamic_parameters(), friction)
            except (ParametrizationError, ConfigurationError):
                truth = None

        gains_t = A(top.table, "gains", ("Lambda", *GAIN_KEYS), sink=[])
        Lambda = F if gains_t is F or q0 is F else A(self.gain, gains_t, "Lambda", nv, robot, q0, 1.0)
        labels = []
        if model_tables is not F:
            for i, mt in enumerate(model_tables):
                label = mt.get("label", f"model {i + 1}")
                if not isinstance(label, str):
                    self.errors.append(ConfigurationError(f"{mt.where('label')}: expected a string, got {label!r}"))
                labels.append(label)
        if par is F or model_tables is F:
            raise self.failure()

        # "true" of each model: the URDF arm, or the arm carrying the model's payload guess
        trues = [A(self.model_truth, robot, par, mt) for mt in model_tables]
        sizes = {"theta": (par.m, par.theta_names), "theta_D": (par.m_D, par.theta_D_names), "theta_C": (par.m_C, par.theta_C_names)}
        bounds_t = A(top.table, "bounds", ESTIMATES, sink=[])
        if bounds_t is F:
            raise self.failure()
        # boxes given explicitly (or about "true") first; a "hull" box needs the estimates
        fixed = {k: A(self.box, bounds_t, k, sizes[k], par, None) for k in ESTIMATES if not is_hull(bounds_t.get(k))}
        estimates = [
            {k: F if true is F or fixed.get(k) is F else A(self.estimate, mt, k, sizes[k], true[j], fixed.get(k))
             for j, k in enumerate(ESTIMATES)}
            for mt, true in zip(model_tables, trues)
        ]
        boxes = dict(fixed)
        for k in ESTIMATES:
            if k not in boxes:
                if any(e[k] is F for e in estimates):
                    boxes[k] = F
                    continue
                boxes[k] = A(self.box, bounds_t, k, sizes[k], par, [e[k] for e in estimates])
                for i, e in enumerate(estimates):
                    if e[k] is None:
                        self.errors.append(ConfigurationError(f"models[{i}].{k}: random within 'bounds' needs an explicit "
                                                              f"bounds.{k} (not a hull of the models)"))

        shared = {k: gains_t.get(k, 1.0) for k in GAIN_KEYS} if gains_t is not F else None
        gains, s_hats = [], []
        for i, mt in enumerate(model_tables):
            own = A(Table, mt.get("gains", {}), mt.where("gains"), GAIN_KEYS, context=f"{mt.where('gains')} (Lambda is "
                    "shared by every model: set it in [gains])", sink=self.errors)
            dims = {"K0": nv, "Lambda1": nv, "Gamma": par.m, "Gamma_D": par.m_D, "Gamma_C": par.m_C}
            g = {}
            for k in GAIN_KEYS:
                table = own if own is not F and own.has(k) else gains_t
                g[k] = F if table is F or q0 is F else A(self.gain, table, k, dims[k], robot, q0, shared[k])
            gains.append(g)
            s_hats.append(A(vector, mt.get("s_hat"), nv, mt.where("s_hat")) if mt.has("s_hat") else None)
        if self.errors:
            raise self.failure()

        t_final, dt = horizon
        models = [AdaptiveModel(e["theta"], e["theta_D"], e["theta_C"], s_hat=s, **g) for e, s, g in zip(estimates, s_hats, gains)]
        lam, T_min, eps0 = switching
        boxes["theta_D_physical"] = self.physical()  # ε, or None (docs/physical.md)
        if boxes["theta_D_physical"] is not None and not kind.physical:  # (it would be dropped: no projection at all)
            readers = ", ".join(repr(k) for k, v in sorted(registry.kinds().items()) if v.physical)
            raise ConfigurationError(f"bounds.theta_D.physical: controller kind {kind.name!r} does not read it, so nothing "
                                     f"would be kept physically consistent; the kinds that do: {readers}")
        spec = BuildSpec(par=par, robot=robot, models=models, labels=tuple(labels), Lambda=Lambda, boxes=boxes, lam=lam,
                         T_min=T_min, eps0=eps0, dt=dt, trajectory=traj, q0=q0, options=options,
                         truth=(par.theta, par.theta_D, par.theta_C))
        with warnings.catch_warnings(record=True) as caught:
            # an initial estimate outside its box is clipped (docs/conventions.md#clipping): said again below, with the file
            warnings.simplefilter("always")
            try:
                controller = kind.build(spec)
            except MmacError as exc:
                raise type(exc)(f"controller (kind {kind.name!r}): {exc}") from exc
        for w in caught:
            warnings.warn(f"{self.source}: {w.message}", UserWarning, stacklevel=3)
        if integrator not in (None, F):
            try:
                controller.integrator = integrator
            except MmacError as exc:
                raise type(exc)(f"integrator (controller kind {kind.name!r}): {exc}") from exc
        if max_substeps not in (None, F):
            controller.max_substeps = max_substeps
        return RunConfig(self.source, name, robot, plant, par, controller, q0, dq0, t_final, dt, method, int(substeps),
                         truth, boxes["theta_D"], tuple(labels), running)

    # ---------------------------------------------------------------- top-level values
    def controller_kind(self):
        """(kind, options) of the [controller] table: its ``kind`` (default "mmac", the
        thesis's scheme) and the table with the keys that kind reads."""
        raw = self.top.get("controller", {})
        kind_t = Table({"kind": raw["kind"]} if isinstance(raw, dict) and "kind" in raw else {}, "controller", ("kind",))
        kind = registry.kind(kind_t.string("kind", tuple(registry.kinds()), default=registry.DEFAULT))
        return kind, self.top.table("controller", ("kind", *kind.options))

    def model_entries(self, models_raw: list) -> list[tuple[dict, str]]:
        """(model table, its path) of every model: a table with a ``grid`` stands for the
        product of the grid's lists, one table per cell, labelled with its cell
        (:func:`mmac.model_grid.expand_table`)."""
        out = []
        for i, m in enumerate(models_raw):
            if "grid" not in m:
                out.append((m, f"models[{i}]"))
                continue
            grid = Table(m["grid"], f"models[{i}].grid", GRID_KEYS)
            cells = expand_table(m, grid.data, grid.path)
            out += [(t, f"models[{i}] (grid cell {c + 1} of {len(cells)}: {label})") for c, (t, label) in enumerate(cells)]
        return out

    def run_name(self, default_name: str) -> str:
        name = self.top.string("name", default=default_name)
        if not re.fullmatch(r"[A-Za-z0-9_-]+", name):
            raise ConfigurationError(f"name: expected letters, digits, '_' or '-' (it names the output files), got {name!r}")
        return name

    def horizon(self, t_final, dt) -> tuple[float, float]:
        t_final = self.top.number("t_final", positive=True) if t_final is None else float(t_final)
        dt = self.top.number("dt", 1e-3, positive=True) if dt is None else float(dt)
        t_final, dt, _ = check_horizon(t_final, dt)  # with the overrides too: at least one step of dt
        return t_final, dt

    def integrator(self, method) -> str | None:
        """The top-level ``integrator`` (None: the controller's default), which the sampled
        loop's :meth:`~mmac.Controller.update` advances the state by: refused for another
        method, where it would do nothing."""
        if not self.top.has("integrator"):
            return None
        value = self.top.string("integrator", INTEGRATORS)
        if method is not _FAILED and method != "sampled":
            raise ConfigurationError(f"integrator: how the sampled loop's update() advances the controller's state; "
                                     f"method = {method!r} integrates it with the plant: use method = \"sampled\"")
        return value

    def max_substeps(self, integrator) -> int | None:
        """The top-level ``max_substeps`` (None: the controller's default), read with
        ``integrator = "rk4"`` only (:attr:`mmac.Controller.max_substeps`)."""
        if not self.top.has("max_substeps"):
            return None
        n = self.top.number("max_substeps", positive=True)
        if n != int(n) or int(n) & (int(n) - 1) or n > MAX_SUBSTEPS:
            raise ConfigurationError(f"max_substeps: expected a power of two (1, 2, 4, …) up to {MAX_SUBSTEPS}, got {n:g}")
        if integrator is not _FAILED and integrator != "rk4":
            raise ConfigurationError("max_substeps: how far integrator = \"rk4\" may split a stiff tick; give "
                                     "integrator = \"rk4\" (with method = \"sampled\") too")
        return int(n)

    def substeps(self) -> float:
        substeps = self.top.number("substeps", 1.0, positive=True)
        if substeps != int(substeps):
            raise ConfigurationError(f"substeps: expected an integer ≥ 1, got {substeps:g}")
        return substeps

    def model_truth(self, robot: Robot, par: Parametrization, mt: Table):
        arm = with_payloads(robot, mt.get("payload"), mt.where("payload")) if mt.has("payload") else robot
        try:
            return par.thetas_of(arm.dynamic_parameters(), par.urdf_friction(arm))  # "true" friction: the URDF's
        except ParametrizationError as exc:
            raise ConfigurationError(f"{mt.where('payload')}: {exc}") from exc

    # ---------------------------------------------------------------- sections
    def arm(self) -> Robot:
        arm = self.top.table("arm", ("robot", "locked_joints"), required=True)
        source = arm.string("robot")
        locked = arm.strings("locked_joints")
        if source.endswith(".urdf") or "/" in source or "\\" in source:
            path = Path(source)
            source = str(path if path.is_absolute() else (self.base_dir / path).resolve())
        try:
            return load_robot(source, locked_joints=locked)
        except MmacError as exc:
            raise type(exc)(f"{arm.where('robot')}: {exc}") from exc

    def parametrization(self, robot: Robot) -> Parametrization:
        """The [parametrization] table's, with its friction columns (docs/friction.md) if asked."""
        p = self.top.table("parametrization", _PAR_KEYS)
        par = self.rigid_parametrization(robot, p)
        if not p.has("friction"):
            if p.has("friction_eps"):
                raise ConfigurationError(f"{p.where('friction_eps')}: only with parametrization.friction")
            return par
        return par.with_friction(p.string("friction", ("viscous", "coulomb", "both")),
                                 eps=p.number("friction_eps", 1e-3, positive=True))

    def rigid_parametrization(self, robot: Robot, p) -> Parametrization:
        from . import thesis

        preset = p.string("preset", PRESETS, default="default")
        if preset == "thesis":
            extra = [k for k in p.data if k not in ("preset", "friction", "friction_eps")]
            if extra:
                raise ConfigurationError(f"{p.where(extra[0])}: the thesis preset declares every block itself; "
                                         "remove it or use preset = \"default\"")
            return thesis.parametrization(robot, D="links" if self.physical() else "thesis")
        declared = {}
        for block in ("inertial", "gravity", "D", "C"):
            if p.has(block):
                combos = p.get(block)
                if not isinstance(combos, dict) or not all(isinstance(c, dict) for c in combos.values()):
                    raise ConfigurationError(f"{p.where(block)}: expected a table of named combinations, "
                                             "{theta1 = {\"link1.Izz\" = 1.0}, ...}")
                declared[block] = {name: {k: number(v, f"{p.where(block)}.{name}.{k}") for k, v in c.items()}
                                   for name, c in combos.items()}
        if self.physical():
            if "D" in declared:
                raise ConfigurationError(f"{p.where('D')}: bounds.theta_D.physical adapts θ_D as link parameters; "
                                         "remove the declared D combinations")
            declared["D"] = "links"
        try:
            if p.has("payload"):
                from .payload import payload_parametrization

                g = Table(p.get("payload"), p.where("payload"), ("link", "grasp"))
                link = g.string("link", robot.link_names, default=robot.link_names[-1])
                grasp = vector(g.get("grasp", [0.0, 0.0, 0.0]), 3, g.where("grasp"))
                return payload_parametrization(robot, link=link, grasp=grasp, known=p.strings("known") or robot.link_names,
                                               zero=p.strings("zero"), **declared)
            return parametrize(robot, known=p.strings("known"), zero=p.strings("zero"), **declared)
        except ParametrizationError as exc:
            raise ParametrizationError(f"parametrization: {exc}") from exc

    def trajectory(self, nv: int):
        """(trajectory, q_d(0)); (None, None) for a minimum-jerk motion that starts at the initial q."""
        tr = self.top.get("trajectory")
        if tr is None:
            self.top.require("trajectory", f"a table with kind = one of {', '.join(TRAJECTORIES)}")
        if not isinstance(tr, dict):
            raise ConfigurationError(f"trajectory: expected a table, got {tr!r}")
        kind = Table({"kind": tr.get("kind")} if "kind" in tr else {}, "trajectory", ("kind",)).string("kind", TRAJECTORIES)
        t = Table(tr, "trajectory", _TRAJECTORY_KEYS[kind], context=f"a {kind} trajectory")
        if kind == "set-point":
            traj = SetPoint(vector(t.require("q_d"), nv, t.where("q_d")))
        elif kind == "sinusoid":
            offset = vector(t.require("offset"), nv, t.where("offset"))
            amplitude = vector(t.require("amplitude"), nv, t.where("amplitude"), broadcast=True)
            omega = vector(t.require("omega"), nv, t.where("omega"), broadcast=True)
            phase = vector(t.get("phase", 0.0), nv, t.where("phase"), broadcast=True)
            traj = Sinusoid(offset, amplitude, omega, phase)
        else:
            t.require("q_goal")
            if not t.has("q_start"):
                return None, None  # starts at the initial q
            traj = self.minimum_jerk(nv, None)
        return traj, traj(0.0)[0]

    def minimum_jerk(self, nv: int, q_start) -> MinimumJerk:
        t = Table(self.top.get("trajectory"), "trajectory", _TRAJECTORY_KEYS["minimum-jerk"])
        if q_start is None or t.has("q_start"):
            if not t.has("q_start"):
                t.require("q_start", "or give initial.q")
            q_start = vector(t.get("q_start"), nv, t.where("q_start"))
        return MinimumJerk(q_start, vector(t.require("q_goal"), nv, t.where("q_goal")), t.number("duration", positive=True),
                           t.number("t0", 0.0, nonnegative=True))

    def plant(self, robot: Robot) -> Robot:
        p = self.top.table("plant", PLANT_KEYS)
        plant = robot
        if p.has("scale"):
            plant = scaled(robot, p.get("scale"), p.where("scale"), number=number)
        if p.has("payload"):
            plant = with_payloads(plant, p.get("payload"), p.where("payload"))
        return plant
