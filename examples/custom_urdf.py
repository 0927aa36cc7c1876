"""Your own arm from a URDF: validation, the default parametrization, a real-time loop.

What a user does with an arm of their own (not a thesis figure; the controller is the
single-model scheme of Ch. 3, (3.7), (3.19)–(3.21), (3.34)–(3.36), (3.40)):

1. Load a URDF by path with ``mmac.load_robot``. By default the example writes a small
   3-joint arm (revolute shoulder, prismatic slide, revolute wrist, in a vertical
   plane) into a temporary folder; ``--urdf PATH`` takes yours.
2. Validation: broken copies of that URDF (a moving link with its mass removed, an
   inertia tensor that breaks the triangle inequality) are rejected with
   ``mmac.URDFError`` naming the file and the link; the messages are printed.
3. The default numeric parametrization ``mmac.parametrize(robot)``: identifiable base
   combinations of the link parameters, found by a rank-revealing QR (sizes and
   table printed).
4. A hardware-style loop: the real arm carries a payload the URDF does not know
   (default 0.3 kg at the tool); the controller starts from the URDF's parameters
   with a θ_D box spanning the arm's rated payload (checked with
   ``mmac.certify_inertia_box``). Each control instant calls
   ``tau = ctrl.update(t, q, dq)`` with the measured state, and the torque is held
   while a plant integrated by the RK4 written below (``rk4_step``) moves on, as a
   motor driver would. The tracking error at the start and at the end is printed,
   with the cost of one ``update()`` against the control period.

    python examples/custom_urdf.py [--urdf PATH] [--t-final 8] [--dt 1e-3] [--out DIR] [--quick]

``--out DIR`` saves the loop's record as a ``SimulationResult`` (``rt_loop.npz`` +
``.json``; V is not evaluated in this loop). ``--quick`` (for CI) runs 2 s.
"""

from __future__ import annotations

import argparse
import tempfile
import time
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np

import mmac
from mmac import AdaptiveController, AdaptiveModel, SimulationResult, Sinusoid

#: A 3-joint arm: shoulder (revolute about y), slide (prismatic along x), wrist (revolute
#: about y); gravity (−z) acts in the plane of motion. Masses 2, 1, 0.5 kg.
ARM_URDF = """<?xml version="1.0"?>
<robot name="rpr_arm">
  <link name="base_link"/>
  <joint name="shoulder" type="revolute">
    <parent link="base_link"/>
    <child link="upper_arm"/>
    <origin xyz="0 0 0.1" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-2.5" upper="2.5" effort="60" velocity="3"/>
  </joint>
  <link name="upper_arm">
    <inertial>
      <origin xyz="0.15 0 0" rpy="0 0 0"/>
      <mass value="2.0"/>
      <inertia ixx="0.002" ixy="0" ixz="0" iyy="0.016" iyz="0" izz="0.016"/>
    </inertial>
  </link>
  <joint name="slide" type="prismatic">
    <parent link="upper_arm"/>
    <child link="slider"/>
    <origin xyz="0.3 0 0" rpy="0 0 0"/>
    <axis xyz="1 0 0"/>
    <limit lower="0.0" upper="0.25" effort="100" velocity="0.5"/>
  </joint>
  <link name="slider">
    <inertial>
      <origin xyz="0.1 0 0" rpy="0 0 0"/>
      <mass value="1.0"/>
      <inertia ixx="0.0005" ixy="0" ixz="0" iyy="0.0036" iyz="0" izz="0.0036"/>
    </inertial>
  </link>
  <joint name="wrist" type="revolute">
    <parent link="slider"/>
    <child link="hand"/>
    <origin xyz="0.2 0 0" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-2.0" upper="2.0" effort="20" velocity="4"/>
  </joint>
  <link name="hand">
    <inertial>
      <origin xyz="0.05 0 0" rpy="0 0 0"/>
      <mass value="0.5"/>
      <inertia ixx="0.001" ixy="0" ixz="0" iyy="0.003" iyz="0" izz="0.003"/>
    </inertial>
  </link>
  <joint name="tool" type="fixed">
    <parent link="hand"/>
    <child link="tool_link"/>
    <origin xyz="0.1 0 0" rpy="0 0 0"/>
  </joint>
  <link name="tool_link"/>
</robot>
"""
#: Where the payload sits, in the last moving link's joint frame (the tool of ARM_URDF;
#: the joint origin for a URDF given with --urdf).
ARM_TOOL = (0.1, 0.0, 0.0)
RATED_PAYLOAD = 0.4  # kg: the θ_D box spans the arm without and with this payload
GAINS = {"kappa": 20.0, "Lambda": 4.0, "Lambda1": 4.0, "Gamma": 2.0, "Gamma_D": 0.2, "Gamma_C": 0.2}
Q0_OFFSET = 0.1  # the arm starts this far (rad or 0.4 × this in m) from q_d(0)


# ============================================================================ URDF handling
def write_arm(folder: Path) -> Path:
    path = Path(folder) / "rpr_arm.urdf"
    path.write_text(ARM_URDF)
    return path


def _moving_joints(root: ET.Element) -> list[ET.Element]:
    return [j for j in root.findall("joint") if j.get("type") in ("revolute", "continuous", "prismatic")]


def _rigid_links(root: ET.Element, link: str) -> list[str]:
    """``link`` and the links attached to it through fixed joints."""
    out = [link]
    for j in root.findall("joint"):
        if j.get("type") == "fixed" and j.find("parent").get("link") == link:
            out += _rigid_links(root, j.find("child").get("link"))
    return out


def broken_copies(path: Path, folder: Path) -> dict[str, Path]:
    """Copies of the URDF at ``path`` with one physical error each: {description: path}."""
    out = {}
    tree = ET.parse(path)
    root = tree.getroot()
    last = _moving_joints(root)[-1].find("child").get("link")
    links = {lk.get("name"): lk for lk in root.findall("link")}
    # 1. the last moving link (and what is fixed to it) without mass
    for name in _rigid_links(root, last):
        inertial = links[name].find("inertial")
        if inertial is not None:
            links[name].remove(inertial)
    out[f"massless moving link '{last}'"] = Path(folder) / "broken_massless.urdf"
    tree.write(out[f"massless moving link '{last}'"])
    # 2. an inertia tensor whose principal moments break the triangle inequality
    tree = ET.parse(path)
    root = tree.getroot()
    for lk in root.findall("link"):
        inertia = lk.find("inertial/inertia")
        if inertia is not None and float(lk.find("inertial/mass").get("value", 0)) > 0:
            iyy, izz = float(inertia.get("iyy")), float(inertia.get("izz"))
            inertia.attrib.update(ixx=f"{3 * (iyy + izz) + 1e-3:g}", ixy="0", ixz="0", iyz="0")
            key = f"link '{lk.get('name')}' with ixx > iyy + izz"
            out[key] = Path(folder) / "broken_inertia.urdf"
            tree.write(out[key])
            break
    return out


# ============================================================================ the loop
def rk4_step(robot: mmac.Robot, q, dq, tau, h: float):
    """One classical RK4 step of q̈ = FD(q, q̇, τ) with the torque τ held over h."""
    f = robot.forward_dynamics
    a1 = f(q, dq, tau)
    q2, v2 = q + 0.5 * h * dq, dq + 0.5 * h * a1
    a2 = f(q2, v2, tau)
    q3, v3 = q + 0.5 * h * v2, dq + 0.5 * h * a2
    a3 = f(q3, v3, tau)
    q4, v4 = q + h * v3, dq + h * a3
    a4 = f(q4, v4, tau)
    return q + h / 6 * (dq + 2 * v2 + 2 * v3 + v4), dq + h / 6 * (a1 + 2 * a2 + 2 * a3 + a4)


def default_trajectory(robot: mmac.Robot) -> Sinusoid:
    """Sinusoids about the middle of each joint range (a quarter of the range, at most 0.5 rad / 0.1 m)."""
    lo, hi = robot.sampling_bounds()  # finite: one turn for a revolute joint without limits
    cap = np.array([0.1 if j.kind == "prismatic" else 0.5 for j in robot.joints])
    amplitude = np.minimum(0.25 * (hi - lo), cap)
    omega = 0.8 + 0.25 * np.arange(robot.nv)
    return Sinusoid(0.5 * (lo + hi), amplitude, omega)


def real_time_loop(ctrl: AdaptiveController, plant: mmac.Robot, q0, dq0, *, t_final: float):
    """Run ``ctrl.update`` at its fixed rate against ``plant``; returns (SimulationResult, update times in s)."""
    dt = ctrl.dt
    steps = round(t_final / dt)
    keys = ("t", "q", "dq", "e", "u", "sigma", "J", "theta", "theta_D", "theta_C", "s_hat", "s_tilde")
    rec = {k: [] for k in keys}
    cost = np.empty(steps + 1)
    q, dq = np.array(q0, float), np.array(dq0, float)
    for k in range(steps + 1):
        t = k * dt
        t0 = time.perf_counter()
        tau = ctrl.update(t, q, dq)  # measured (q, q̇) in, torque out
        cost[k] = time.perf_counter() - t0
        st = ctrl.state
        for key, val in (("t", t), ("q", q), ("dq", dq), ("e", q - ctrl.trajectory(t)[0]), ("u", tau), ("sigma", st.sigma),
                         ("J", st.J), ("theta", st.theta), ("theta_D", st.theta_D), ("theta_C", st.theta_C),
                         ("s_hat", st.s_hat), ("s_tilde", st.s_tilde)):
            rec[key].append(np.array(val, dtype=float) if key != "sigma" else val)
        if k < steps:
            q, dq = rk4_step(plant, q, dq, tau, dt)  # the arm moves on with τ held
            if not (np.all(np.isfinite(q)) and np.all(np.isfinite(dq))):
                raise mmac.SimulationError(f"the plant state became non-finite at t = {t:g}")
    arrays = {k: np.array(v, dtype=int if k == "sigma" else float) for k, v in rec.items()}
    core = {k: arrays.pop(k) for k in ("t", "q", "dq", "e", "u", "sigma")}
    signals = dict(arrays, V=np.full((steps + 1, ctrl.N), np.nan))
    result = SimulationResult(**core, signals=signals, specs={s.name: s.as_dict() for s in ctrl.signal_specs}, switches=[],
                              info={"method": "real-time loop (update() + RK4 plant, torque held)", "dt": dt,
                                    "t_final": steps * dt, "plant": plant.name, "controller": "AdaptiveController",
                                    "N": ctrl.N, "status": "complete", "V_note": "V not evaluated in this loop"})
    return result, cost


# ============================================================================ main
def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--urdf", type=Path, default=None, metavar="PATH", help="your URDF (default: a 3-joint arm written to a temp dir)")
    ap.add_argument("--payload", type=float, default=0.3, help="payload of the real arm, unknown to the URDF, in kg (default: %(default)s)")
    ap.add_argument("--t-final", type=float, default=None, help="horizon in s (default 8, or 2 with --quick)")
    ap.add_argument("--dt", type=float, default=1e-3, help="control period in s (default: %(default)s)")
    ap.add_argument("--out", type=Path, default=None, metavar="DIR", help="save the loop's record there (rt_loop.npz + .json)")
    ap.add_argument("--quick", action="store_true", help="a short run for CI (2 s)")
    args = ap.parse_args(argv)
    t_final = args.t_final if args.t_final is not None else (2.0 if args.quick else 8.0)

    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        path = args.urdf if args.urdf is not None else write_arm(tmp)
        robot = mmac.load_robot(path)
        print(f"loaded {path}: {robot!r}")
        for j in robot.joints:
            print(f"  {j.name:10s} {j.kind:10s} moves {j.link:10s} range [{j.lower:g}, {j.upper:g}]")

        print("\nvalidation of broken copies:")
        for what, bad in broken_copies(path, tmp).items():
            try:
                mmac.load_robot(bad)
                print(f"  {what}: loaded without error (not caught!)")
            except mmac.URDFError as exc:
                print(f"  {what}: URDFError: {exc}")

    par = mmac.parametrize(robot)
    print(f"\ndefault parametrization: {par!r} (10 nv = {10 * robot.nv} link parameters; "
          f"θ: {par.m} = {par.inertial.stop} inertial + {par.m - par.inertial.stop} gravity, θ_D: {par.m_D}, θ_C: {par.m_C})")
    print(par.describe())

    tool = ARM_TOOL if args.urdf is None else (0.0, 0.0, 0.0)
    theta0 = par.thetas_of(robot.dynamic_parameters())  # the controller starts from the URDF
    rated = par.thetas_of(robot.with_payload(RATED_PAYLOAD, com=tool).dynamic_parameters())
    lo, hi = np.minimum(theta0[1], rated[1]), np.maximum(theta0[1], rated[1])
    pad = 0.05 * (hi - lo)
    lo, hi = lo - pad, hi + pad
    cert = mmac.certify_inertia_box(par, lo, hi, samples=500 if args.quick else 2000)
    print(f"\nθ_D box: the URDF arm without and with its rated {RATED_PAYLOAD:g} kg payload, widened by 5% of each width")
    print(f"  certificate: {cert.verdict.upper()}, min λ(D̂) = {cert.min_eigenvalue:.4g} over {cert.n_vertices} vertices "
          f"and {cert.n_q_samples} sampled q ({'exact in θ_D' if not cert.conservative else 'Weyl bound'}, sampled in q)")
    if not cert.passed:
        print("  WARNING: not certified, the box is used anyway (D̂ may become singular)")

    plant = robot.with_payload(args.payload, com=tool)
    truth = par.thetas_of(plant.dynamic_parameters())
    traj = default_trajectory(robot)
    qd0 = traj(0.0)[0]
    D0 = robot.mass_matrix(qd0)
    g = GAINS
    model = AdaptiveModel(*theta0, K0=np.diag(g["kappa"] * np.diag(D0)), Lambda1=g["Lambda1"], Gamma=g["Gamma"],
                          Gamma_D=g["Gamma_D"], Gamma_C=g["Gamma_C"])
    ctrl = AdaptiveController(par, [model], Lambda=g["Lambda"], theta_D_bounds=(lo, hi), dt=args.dt, trajectory=traj)
    offset = np.array([(0.4 if j.kind == "prismatic" else 1.0) * Q0_OFFSET * (-1) ** i for i, j in enumerate(robot.joints)])
    q0 = np.clip(qd0 + offset, robot.lower, robot.upper)
    print(f"\nreal-time loop: real arm = URDF + {args.payload:g} kg at {list(tool)} on {robot.link_names[-1]}; "
          f"update() at {1 / args.dt:g} Hz for {t_final:g} s, plant by RK4 with the torque held")

    res, cost = real_time_loop(ctrl, plant, q0, np.zeros(robot.nv), t_final=t_final)
    err = np.abs(res.e).max(axis=1)
    last = res.t >= res.t[-1] - min(1.0, 0.5 * res.t[-1])
    print(f"  ‖e‖∞ at t = 0: {err[0]:.4f};  max ‖e‖∞ over the last {res.t[-1] - res.t[last][0]:g} s: {err[last].max():.5f};  "
          f"final ‖e‖∞: {err[-1]:.5f}  (e = q − q_d, rad or m)")
    print(f"  final tracking error e = {np.array2string(res.e[-1], precision=5)}")
    for label, part in (("gravity", par.gravity), ("inertial", par.inertial)):
        th_err = np.abs(res.theta[:, 0, part] - truth[0][part]).max(axis=1)
        print(f"  {label} part of θ, ‖θ̂ − θ‖∞ against the real arm: {th_err[0]:.4f} at t = 0, {th_err[-1]:.4f} at the end")
    print(f"  θ_D moved by at most {np.ptp(res.theta_D[:, 0], axis=0).max():.2g} and θ_C by {np.ptp(res.theta_C[:, 0], axis=0).max():.2g}: "
          "their laws (3.35), (3.20) are driven by ŝ, which for the applied model follows dŝ/dt = −Λ1 ŝ (3.41) "
          "from ŝ(0) = 0 (up to the torque hold)")
    print(f"  update(): median {1e6 * np.median(cost):.0f} µs, 99th percentile {1e6 * np.quantile(cost, 0.99):.0f} µs "
          f"(control period {1e6 * args.dt:.0f} µs)")
    if args.out is not None:
        npz, js = res.save(args.out / "rt_loop")
        print(f"\nsaved: {npz}, {js}")
    if not err[last].max() < err[0]:
        print("the tracking error did not decrease")
        return 1
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
