"""Plans flown in RotorPy: BidirectionalMultirotor + flipsnap's Controller through flips, and
an all-'+' plan with RotorPy's stock Multirotor and SE3Control. Errors are measured against
the plan (position, attitude) at every simulator step."""

import numpy as np
import pytest

import flipsnap
from conftest import PROBLEMS

rotorpy = pytest.importorskip("rotorpy", reason="RotorPy is not installed (pip install rotorpy)")

from rotorpy.controllers.quadrotor_control import SE3Control  # noqa: E402
from rotorpy.environments import Environment  # noqa: E402
from rotorpy.simulate import ExitStatus  # noqa: E402
from rotorpy.vehicles.multirotor import Multirotor  # noqa: E402
from scipy.spatial.transform import Rotation  # noqa: E402

from flipsnap.rotorpy import (  # noqa: E402
    BidirectionalMultirotor,
    Controller,
    Trajectory,
    initial_state,
    quad_params,
)

NORMAL = (ExitStatus.COMPLETE, ExitStatus.TIMEOUT)

#: RotorPy's Crazyflie motor time constant before RotorPy 3 (it is 0.072 s since): the flips
#: of experiment 1 need rotor speeds to reverse within tens of milliseconds, which a 72 ms
#: motor cannot do within the speed limit (docs/python.md gives the measured errors).
FAST_MOTORS = 0.005


def errors(plan, result):
    t = np.clip(result["time"], 0.0, plan.duration)
    ref = plan.sample(t)
    e = np.linalg.norm(result["state"]["x"] - ref["position"], axis=1)
    planned = Rotation.from_quat(ref["quaternion"][:, [1, 2, 3, 0]])
    att = (Rotation.from_quat(result["state"]["q"]) * planned.inv()).magnitude()
    return {
        "rms": float(np.sqrt(np.mean(e ** 2))),
        "max": float(e.max()),
        "att_deg": float(np.degrees(att.max())),
        "rotor": float(np.abs(result["state"]["rotor_speeds"]).max()),
        "cmd": float(np.abs(result["control"]["cmd_motor_speeds"]).max()),
    }


def fly(plan, tau=None):
    overrides = {} if tau is None else {"tau_m": tau}
    env = Environment(vehicle=BidirectionalMultirotor(quad_params(plan, **overrides)),
                      controller=Controller(plan, motor_time_constant=tau),
                      trajectory=Trajectory(plan), sim_rate=500)
    result = env.run(t_final=plan.duration)
    return result, errors(plan, result)


@pytest.mark.parametrize("stem, tau", [("exp1a-mid-switch", FAST_MOTORS), ("exp3-window", None)])
def test_flip_flown_in_rotorpy_within_the_bounds(stem, tau):
    plan = flipsnap.plan_file(PROBLEMS / f"{stem}.toml")
    assert plan.switch_waypoints, "the plan has a posture switch"
    result, e = fly(plan, tau)
    print(stem, e)
    assert result["exit"] in NORMAL, result["exit"]
    assert e["rms"] < 0.05 and e["max"] < 0.10, e
    assert e["att_deg"] < 5.0, e
    limit = plan.vehicle["max_rotor_speed"]
    assert e["rotor"] <= limit and e["cmd"] <= limit, e
    # The flight went through reversed thrust: every rotor ran backwards for a while.
    assert np.all(result["state"]["rotor_speeds"].min(axis=0) < -500)
    assert result["time"][-1] == pytest.approx(plan.duration, abs=2.5e-3)


def test_flipsnap_simulator_meets_the_same_bounds(cli, tmp_path):
    # flipsnap's own simulator (no motor dynamics) on the same plan, as a cross-check.
    target = tmp_path / "exp3.json"
    cli("solve", PROBLEMS / "exp3-window.toml", "--output", target, check=0)
    r = cli("simulate", target, "--json", check=0)
    import json
    own = json.loads(r.stdout)
    assert own["rms_position_error"] < 0.05 and own["max_attitude_error_deg"] < 5.0
    assert not own["rotor_limit_exceeded"]


def test_signed_rotor_model_matches_the_planner_allocation():
    # BidirectionalMultirotor's wrench of signed speeds equals flipsnap's planned thrust and
    # moments (eq. 3) at every sample of a flip, reversed rotors included.
    plan = flipsnap.plan_file(PROBLEMS / "exp1b-two-switches.toml")
    vehicle = BidirectionalMultirotor(quad_params(plan))
    s = plan.sample(np.linspace(0.0, plan.duration, 301))
    for speeds, thrust, moments in zip(s["rotor_speeds"], s["thrust"], s["moments"]):
        f, m = vehicle.compute_body_wrench(np.zeros(3), speeds, np.zeros(3))
        assert f[:2] == pytest.approx([0.0, 0.0]) and f[2] == pytest.approx(thrust, rel=1e-9, abs=1e-12)
        assert m == pytest.approx(moments, rel=1e-9, abs=1e-12)
    assert (s["rotor_speeds"] < 0).any() and (s["thrust"] < 0).any()


def test_trajectory_is_rotorpy_flat_outputs_held_at_the_end():
    plan = flipsnap.plan_file(PROBLEMS / "exp1a-mid-switch.toml")
    traj = Trajectory(plan)
    s = plan.sample(1.25)
    f = traj.update(1.25)
    assert set(f) == {"x", "x_dot", "x_ddot", "x_dddot", "x_ddddot", "yaw", "yaw_dot", "yaw_ddot"}
    for a, b in [("x", "position"), ("x_dot", "velocity"), ("x_ddot", "acceleration"),
                 ("x_dddot", "jerk"), ("x_ddddot", "snap")]:
        assert np.array_equal(f[a], s[b])
    assert f["yaw"] == s["yaw"]
    end = plan.sample(plan.duration)
    for t in (plan.duration + 3.0, np.inf):
        assert np.array_equal(traj.update(t)["x"], end["position"])
    # Finite differences of the flat outputs agree with their derivatives.
    h = 1e-5
    fd = (traj.update(1.25 + h)["x_ddot"] - traj.update(1.25 - h)["x_ddot"]) / (2 * h)
    assert fd == pytest.approx(f["x_dddot"], rel=1e-5, abs=1e-6)
    fy = (traj.update(1.25 + h)["yaw"] - traj.update(1.25 - h)["yaw"]) / (2 * h)
    assert fy == pytest.approx(f["yaw_dot"], rel=1e-5, abs=1e-6)


def test_controller_without_error_commands_the_planned_rotor_speeds():
    plan = flipsnap.plan_file(PROBLEMS / "exp3-window.toml")
    ctrl = Controller(plan, motor_time_constant=0.0)
    for t in np.linspace(0.05, plan.duration - 0.05, 23):
        state = initial_state(plan) if t == 0 else None
        ref = plan.sample(t)
        state = {"x": ref["position"], "v": ref["velocity"], "q": ref["quaternion"][[1, 2, 3, 0]],
                 "w": ref["angular_velocity"], "rotor_speeds": ref["rotor_speeds"]}
        c = ctrl.update(t, state, None)
        assert c["cmd_motor_speeds"] == pytest.approx(ref["rotor_speeds"], rel=1e-6, abs=1e-3)
        assert c["cmd_thrust"] == pytest.approx(ref["thrust"], rel=1e-9)
        assert c["cmd_q"] == pytest.approx(ref["quaternion"][[1, 2, 3, 0]], abs=1e-9)


def test_all_plus_plan_flown_with_rotorpy_stock_multirotor_and_se3control():
    text = """format = 1
name = "all-plus"
[timing]
nominal_speed = 0.5
[[waypoints]]
position = [0.0, 0.0, 0.0]
[[waypoints]]
position = [1.0, 0.5, 0.5]
[[waypoints]]
position = [2.0, 0.0, 1.0]
[modes]
postures = ["+", "+"]
"""
    plan = flipsnap.plan_toml(text)
    assert plan.postures == "++"
    params = quad_params(plan, rotor_speed_min=0.0)   # stock rotors do not reverse
    start = params.pop("flipsnap_initial_state")
    vehicle = Multirotor(params, initial_state=start, aero=False)
    env = Environment(vehicle=vehicle, controller=SE3Control(params), trajectory=Trajectory(plan),
                      sim_rate=500)
    result = env.run(t_final=plan.duration)
    e = errors(plan, result)
    print("all-plus", e)
    assert result["exit"] in NORMAL
    assert e["rms"] < 0.05, e


def test_without_trajectory_is_refused():
    plan = flipsnap.plan_file(PROBLEMS / "gallery-infeasible.toml")
    for make in (Trajectory, Controller, quad_params):
        with pytest.raises(ValueError, match="no trajectory"):
            make(plan)
