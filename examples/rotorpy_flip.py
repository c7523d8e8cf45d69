"""Plan experiment 1 of the paper (a posture switch: free fall, then inverted flight), fly it
in RotorPy with reversible propellers, and plot the planned and flown paths and the rotor
speeds.

    pip install ./python rotorpy matplotlib
    python examples/rotorpy_flip.py                         # writes rotorpy_flip.png
    python examples/rotorpy_flip.py --tau 0.072 --output slow-motors.png

`--tau` is the motor time constant of the simulated vehicle (RotorPy's Crazyflie file says
0.072 s; 0.005 s is its value before RotorPy 3). Errors are printed; see docs/python.md.
"""

import argparse
import pathlib

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from rotorpy.environments import Environment  # noqa: E402
from scipy.spatial.transform import Rotation  # noqa: E402

import flipsnap  # noqa: E402
from flipsnap.rotorpy import BidirectionalMultirotor, Controller, Trajectory, quad_params  # noqa: E402

ROOT = pathlib.Path(__file__).resolve().parents[1]


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("problem", nargs="?", default=str(ROOT / "problems" / "exp1a-mid-switch.toml"))
    ap.add_argument("--tau", type=float, default=0.005, help="motor time constant, s")
    ap.add_argument("--output", default="rotorpy_flip.png")
    a = ap.parse_args()

    plan = flipsnap.plan_file(a.problem)
    print(plan, "switches at waypoints", plan.switch_waypoints)
    env = Environment(vehicle=BidirectionalMultirotor(quad_params(plan, tau_m=a.tau)),
                      controller=Controller(plan, motor_time_constant=a.tau),
                      trajectory=Trajectory(plan), sim_rate=500)
    result = env.run(t_final=plan.duration)

    t = result["time"]
    ref = plan.sample(np.clip(t, 0.0, plan.duration))
    flown = result["state"]["x"]
    e = np.linalg.norm(flown - ref["position"], axis=1)
    att = (Rotation.from_quat(result["state"]["q"])
           * Rotation.from_quat(ref["quaternion"][:, [1, 2, 3, 0]]).inv()).magnitude()
    print(f"RotorPy exit: {result['exit'].value}")
    print(f"position error: rms {1e3 * np.sqrt(np.mean(e**2)):.2f} mm, max {1e3 * e.max():.2f} mm; "
          f"attitude error max {np.degrees(att.max()):.2f} deg; "
          f"max |rotor speed| {np.abs(result['state']['rotor_speeds']).max():.0f} rad/s "
          f"(limit {plan.vehicle['max_rotor_speed']:.0f})")

    fig, (ax1, ax2) = plt.subplots(1, 2, figsize=(12, 4.5))
    ax1.plot(ref["position"][:, 1], ref["position"][:, 2], "k--", label="planned")
    ax1.plot(flown[:, 1], flown[:, 2], "C0", alpha=0.8, label="flown (RotorPy)")
    for w in plan.switch_waypoints:
        p = plan.sample(plan.knots[w])["position"]
        ax1.plot(p[1], p[2], "rv", ms=9, label="posture switch (free fall)")
    ax1.set_xlabel("y, m")
    ax1.set_ylabel("z, m")
    ax1.set_aspect("equal")
    ax1.legend()
    ax1.set_title(f"{plan.problem}: postures {plan.postures}")
    for i in range(4):
        ax2.plot(t, result["state"]["rotor_speeds"][:, i], f"C{i}", label=f"rotor {i + 1} (flown)")
        ax2.plot(t, ref["rotor_speeds"][:, i], f"C{i}:", lw=1)
    limit = plan.vehicle["max_rotor_speed"]
    ax2.axhline(limit, color="r", lw=0.8)
    ax2.axhline(-limit, color="r", lw=0.8)
    for w in plan.switch_waypoints:
        ax2.axvline(plan.knots[w], color="k", lw=0.8, ls="--")
    ax2.set_xlabel("t, s")
    ax2.set_ylabel("signed rotor speed, rad/s (dotted: planned)")
    ax2.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(a.output, dpi=110)
    print("figure:", a.output)


if __name__ == "__main__":
    main()
