"""flipsnap from Python in a notebook's worth of lines.

    pip install ./python
    python examples/quickstart.py
"""

import pathlib
import pickle

import numpy as np

import flipsnap

ROOT = pathlib.Path(__file__).resolve().parents[1]

# 1. Plan a shipped problem: the planner searches the posture sequence (branch-and-bound).
plan = flipsnap.plan_file(ROOT / "problems" / "exp1-search.toml")
print(plan.status, plan.postures, f"cost {plan.cost:.6e}", f"{plan.duration:.3f} s")
print("search:", plan.search["method"], plan.search["qp_solves"], "convex solves")

# 2. Sample the full state: numpy arrays with the JSON's sample keys.
t = np.linspace(0.0, plan.duration, 5)
s = plan.sample(t)
print("rotor speeds (rad/s, signed):\n", np.round(s["rotor_speeds"]))
print("modes:", s["mode"].tolist())

# 3. A problem written in code: climb and end inverted; where to flip is the planner's choice.
text = """
format = 1
name = "inverted-arrival"
[timing]
nominal_speed = 1.5
[[waypoints]]
position = [0.0, 0.0, 0.0]
[[waypoints]]
position = [0.0, 1.5, 1.0]
[[waypoints]]
position = [0.0, 3.0, 1.5]
[[waypoints]]
position = [0.0, 4.5, 1.0]
[modes]
search = "branch-and-bound"
start = "+"
end = "-"
"""
inverted = flipsnap.plan_toml(text)
print(inverted)

# 4. Bad input names the key, as the CLI does.
try:
    flipsnap.plan_toml(text.replace("nominal_speed = 1.5", "nominal_speed = -1"))
except flipsnap.InputError as e:
    print("InputError:", e.key, "-", e)

# 5. The CLI's JSON, and plans that pickle (e.g. as Ray or multiprocessing results).
json_text = plan.to_json(rate=50)
assert pickle.loads(pickle.dumps(plan)).to_json(rate=50) == json_text
print(len(json_text), "characters of JSON; pickling round trip unchanged")
