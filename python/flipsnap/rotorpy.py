"""Fly flipsnap plans in RotorPy (https://github.com/spencerfolk/rotorpy).

    from rotorpy.environments import Environment
    from flipsnap.rotorpy import BidirectionalMultirotor, Controller, Trajectory, quad_params

    plan = flipsnap.plan_file("problems/exp1a-mid-switch.toml")
    env = Environment(vehicle=BidirectionalMultirotor(quad_params(plan)),
                      controller=Controller(plan), trajectory=Trajectory(plan), sim_rate=500)
    result = env.run(t_final=plan.duration)

- :class:`Trajectory`: RotorPy's trajectory interface (``update(t)`` -> flat outputs).
- :func:`quad_params`: RotorPy's parameter dict for the plan's vehicle ('+' rotor layout).
- :class:`BidirectionalMultirotor`: RotorPy's ``Multirotor`` whose rotors make signed
  thrust and drag torque ``k s |s|`` (reversed propellers push the other way).
- :class:`Controller`: flipsnap's posture-aware SE(3) tracking law, computed in Rust.

RotorPy is imported only by :func:`quad_params` and :class:`BidirectionalMultirotor`;
``Trajectory`` and ``Controller`` need numpy alone.
"""

import copy

import numpy as np

from . import Plan, _flipsnap

__all__ = ["Trajectory", "Controller", "quad_params", "BidirectionalMultirotor", "INITIAL_STATE_KEY"]

#: Key of :func:`quad_params`'s dict holding the plan's initial state (RotorPy's state dict),
#: used by :class:`BidirectionalMultirotor` when no ``initial_state`` is given.
INITIAL_STATE_KEY = "flipsnap_initial_state"

_MISSING = (
    "flipsnap.rotorpy.{what} needs RotorPy, which is not installed: "
    "`pip install rotorpy` (or `pip install 'flipsnap[rotorpy]'`). ({error})"
)


def _import_rotorpy(what):
    try:
        from rotorpy.vehicles.crazyflie_params import quad_params as crazyflie
        from rotorpy.vehicles.multirotor import Multirotor
    except ImportError as e:  # pragma: no cover - exercised only without rotorpy
        raise ImportError(_MISSING.format(what=what, error=e)) from e
    return crazyflie, Multirotor


def _need_trajectory(plan, what):
    if not isinstance(plan, Plan):
        raise TypeError(f"{what}: expected a flipsnap.Plan, got {type(plan).__name__}")
    if plan.duration is None:
        raise ValueError(f"{what}: plan {plan.problem} has status {plan.status} and no trajectory")


def _xyzw(q_wxyz):
    return np.array([q_wxyz[1], q_wxyz[2], q_wxyz[3], q_wxyz[0]])


class Trajectory:
    """A plan as RotorPy's trajectory: ``update(t)`` returns the flat outputs ``x``, ``x_dot``,
    ``x_ddot``, ``x_dddot``, ``x_ddddot`` (m, s) and ``yaw``, ``yaw_dot``, ``yaw_ddot`` (the
    chart-local yaw of the plan), held at the end state after the last waypoint."""

    def __init__(self, plan: Plan):
        _need_trajectory(plan, "Trajectory")
        self.plan = plan
        self._raw = plan._raw

    def update(self, t):
        f = self._raw.flat_output(float(t))
        return {
            "x": np.array(f[0:3]),
            "x_dot": np.array(f[3:6]),
            "x_ddot": np.array(f[6:9]),
            "x_dddot": np.array(f[9:12]),
            "x_ddddot": np.array(f[12:15]),
            "yaw": f[15],
            "yaw_dot": f[16],
            "yaw_ddot": f[17],
        }


def initial_state(plan: Plan):
    """RotorPy's state dict at the plan's start (``q`` as ``[x, y, z, w]``, signed rotor
    speeds, no wind)."""
    _need_trajectory(plan, "initial_state")
    s = plan.sample(0.0)
    return {
        "x": s["position"].copy(),
        "v": s["velocity"].copy(),
        "q": _xyzw(s["quaternion"]),
        "w": s["angular_velocity"].copy(),
        "wind": np.zeros(3),
        "rotor_speeds": s["rotor_speeds"].copy(),
    }


def quad_params(plan: Plan, **overrides):
    """RotorPy's parameter dict for the plan's vehicle.

    From the plan: mass, inertia (diagonal), the '+' rotor positions (rotors on +b1, +b2,
    -b1, -b2 at ``arm_length``) and drag-torque directions (+, -, +, -, flipsnap's eq. 3),
    ``k_eta = k_f``, ``k_m``, ``rotor_speed_max = max_rotor_speed`` and
    ``rotor_speed_min = -max_rotor_speed`` (reversible propellers). Everything else
    (motor time constant ``tau_m``, rotor aerodynamics, low-level gains) from RotorPy's
    Crazyflie file; frame drag zero. ``overrides`` replace keys (e.g. ``tau_m=0.03``).
    The plan's initial state is under :data:`INITIAL_STATE_KEY`.
    """
    _need_trajectory(plan, "quad_params")
    crazyflie, _ = _import_rotorpy("quad_params")
    v = plan.vehicle
    L = v["arm_length"]
    p = copy.deepcopy(crazyflie)
    p.update({
        "mass": v["mass"],
        "Ixx": v["inertia"][0],
        "Iyy": v["inertia"][1],
        "Izz": v["inertia"][2],
        "Ixy": 0.0,
        "Iyz": 0.0,
        "Ixz": 0.0,
        "num_rotors": 4,
        "rotor_pos": {
            "r1": np.array([L, 0.0, 0.0]),
            "r2": np.array([0.0, L, 0.0]),
            "r3": np.array([-L, 0.0, 0.0]),
            "r4": np.array([0.0, -L, 0.0]),
        },
        "rotor_directions": np.array([1, -1, 1, -1]),
        "c_Dx": 0.0,
        "c_Dy": 0.0,
        "c_Dz": 0.0,
        "k_eta": v["k_f"],
        "k_m": v["k_m"],
        "rotor_speed_min": -v["max_rotor_speed"],
        "rotor_speed_max": v["max_rotor_speed"],
        "motor_noise_std": 0.0,
        INITIAL_STATE_KEY: initial_state(plan),
    })
    p.update(overrides)
    return p


def _crazyflie_tau():
    """RotorPy's Crazyflie motor time constant (the default of :func:`quad_params`), 0 without
    RotorPy."""
    try:
        from rotorpy.vehicles.crazyflie_params import quad_params as crazyflie
    except ImportError:
        return 0.0
    return float(crazyflie["tau_m"])


def _multirotor_class():
    _, Multirotor = _import_rotorpy("BidirectionalMultirotor")

    class BidirectionalMultirotor(Multirotor):
        """RotorPy's ``Multirotor`` with reversible propellers: rotor ``i`` at signed speed
        ``s_i`` makes thrust ``k_eta s_i |s_i|`` along b3 and drag torque
        ``dir_i k_m s_i |s_i|`` (RotorPy's own model is ``k w^2``, always positive). The
        integrator, motor dynamics (``tau_m``) and rotor speed limits are RotorPy's;
        aerodynamics are off (RotorPy's rotor drag model assumes positive speeds).

        ``initial_state`` defaults to the plan's start when ``quad_params`` came from
        :func:`quad_params`, else to RotorPy's hover at the origin.
        """

        def __init__(self, quad_params, initial_state=None, control_abstraction="cmd_motor_speeds",
                     aero=False, **kwargs):
            if aero:
                raise ValueError("BidirectionalMultirotor: aero=True is not supported "
                                 "(RotorPy's rotor drag model assumes positive rotor speeds)")
            params = {k: v for k, v in quad_params.items() if k != INITIAL_STATE_KEY}
            if initial_state is None:
                initial_state = quad_params.get(INITIAL_STATE_KEY)
            if initial_state is None:
                super().__init__(params, control_abstraction=control_abstraction, aero=False, **kwargs)
            else:
                super().__init__(params, initial_state=copy.deepcopy(initial_state),
                                 control_abstraction=control_abstraction, aero=False, **kwargs)

        def compute_body_wrench(self, body_rates, rotor_speeds, body_airspeed_vector):
            u = rotor_speeds * np.abs(rotor_speeds)          # s |s|, signed
            T = np.zeros((3, self.num_rotors))
            T[2, :] = self.k_eta * u
            # Moments of the rotor forces, r_i x T_i, plus the signed drag torques.
            M_force = np.cross(self.rotor_geometry, T.T).sum(axis=0)
            M_yaw = np.zeros(3)
            M_yaw[2] = np.sum(self.rotor_dir * self.k_m * u)
            return (T.sum(axis=1), M_force + M_yaw)

    return BidirectionalMultirotor


_CLASSES = {}


def __getattr__(name):
    # RotorPy is imported on first use of BidirectionalMultirotor (PEP 562).
    if name == "BidirectionalMultirotor":
        if name not in _CLASSES:
            _CLASSES[name] = _multirotor_class()
        return _CLASSES[name]
    raise AttributeError(f"module 'flipsnap.rotorpy' has no attribute {name!r}")


class Controller:
    """flipsnap's posture-aware SE(3) tracking controller with RotorPy's interface.

    ``update(t, state, flat_output)`` returns RotorPy's control dict: ``cmd_motor_speeds``
    (signed, rad/s), ``cmd_motor_thrusts`` (signed, N), ``cmd_thrust`` (signed net thrust),
    ``cmd_moment``, ``cmd_q`` (``[x, y, z, w]``), ``cmd_w``, ``cmd_v``, ``cmd_acc``. The law
    (flipsnap's ``tools::sim::se3_command``, the one ``flipsnap simulate --controller se3``
    uses) runs in Rust and tracks the plan's full state (attitude and body rates included,
    which RotorPy's flat outputs lack); ``flat_output`` is not used. Gains: the simulator's
    (position 4 rad/s, attitude 25 rad/s, critically damped) unless given.
    """

    def __init__(self, plan: Plan, position_frequency=None, attitude_frequency=None,
                 motor_time_constant=None, motor_bandwidth=None, rate_step=1e-3):
        _need_trajectory(plan, "Controller")
        if motor_time_constant is None:
            motor_time_constant = _crazyflie_tau()
        self.plan = plan
        v = plan.vehicle
        self._k_f = v["k_f"]
        self._mass = v["mass"]
        self._g = np.array([0.0, 0.0, plan.gravity])
        self.motor_time_constant = float(motor_time_constant)
        if motor_bandwidth is None:
            # Twice the motors' own rate, at least 50/s (measured best, docs/python.md).
            motor_bandwidth = max(50.0, 2.0 / self.motor_time_constant) if self.motor_time_constant > 0 else 50.0
        self._raw = _flipsnap.RawController(plan._raw, position_frequency, attitude_frequency,
                                            self.motor_time_constant, float(motor_bandwidth), float(rate_step))

    def update(self, t, state, flat_output=None):
        q = state["q"]
        speeds = state.get("rotor_speeds")
        out = self._raw.update(float(t), [float(c) for c in state["x"]], [float(c) for c in state["v"]],
                               [float(q[3]), float(q[0]), float(q[1]), float(q[2])],
                               [float(c) for c in state["w"]],
                               None if speeds is None else [float(c) for c in speeds])
        speeds = np.array(out[0:4])
        return {
            "cmd_motor_speeds": speeds,
            "cmd_motor_thrusts": self._k_f * speeds * np.abs(speeds),
            "cmd_thrust": out[4],
            "cmd_moment": np.array(out[5:8]),
            "cmd_q": _xyzw(out[8:12]),
            "cmd_w": np.array(out[16:19]),
            "cmd_v": np.array(out[19:22]),
            "cmd_acc": np.array(out[22:25]) + self._g,
        }
