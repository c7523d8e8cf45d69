"""flipsnap: trajectory planning for bidirectional quadrotors (reversible propellers).

Plan a problem file (the TOML format of ``flipsnap solve``)::

    import flipsnap
    plan = flipsnap.plan_file("problems/exp1a-mid-switch.toml")
    plan.status, plan.postures, plan.cost        # 'optimal', '++--', 1.23e+03
    s = plan.sample([0.0, 1.0, 2.0])             # dict of numpy arrays (JSON sample keys)
    text = plan.to_json(rate=100)                # exactly the CLI's JSON

Planning runs in Rust with the GIL released. Bad input raises :class:`InputError` (a
``ValueError`` with ``.file``, ``.key``, ``.line``); a planner failure raises
:class:`PlanError`. ``flipsnap.rotorpy`` flies plans in RotorPy. See docs/python.md.
"""

import json as _json
from typing import Dict, List, Optional, Sequence, Union

import numpy as _np

from . import _flipsnap
from ._flipsnap import InputError, PlanError

__all__ = [
    "InputError",
    "PlanError",
    "Plan",
    "plan_file",
    "plan_toml",
    "plan_many",
    "SAMPLE_KEYS",
]

__version__ = _flipsnap.version()

#: The JSON's ``samples`` keys, in its order, with the width of each (None: a scalar).
SAMPLE_KEYS = {
    "t": None,
    "mode": None,
    "position": 3,
    "velocity": 3,
    "acceleration": 3,
    "jerk": 3,
    "snap": 3,
    "yaw": None,
    "quaternion": 4,
    "angular_velocity": 3,
    "angular_acceleration": 3,
    "thrust": None,
    "moments": 3,
    "rotor_speeds": 4,
}


class Plan:
    """A planned (or unsolvable) problem: status, postures, cost and the full trajectory.

    Immutable. Pickles through its JSON (so it travels as a Ray task result) and comes back
    unchanged: the same ``to_json`` text at every rate and the same samples.
    """

    __slots__ = ("_raw", "_blocks")

    def __init__(self, raw):
        if not isinstance(raw, _flipsnap.RawPlan):
            raise TypeError("Plan is made by plan_file, plan_toml or plan_many")
        self._raw = raw
        self._blocks = None

    # -- the JSON's header -------------------------------------------------------------
    @property
    def problem(self) -> str:
        """Problem name."""
        return self._raw.problem

    @property
    def status(self) -> str:
        """``"optimal"``, ``"infeasible"``, ``"not_flyable"`` or ``"limit_reached"``."""
        return self._raw.status

    @property
    def message(self) -> str:
        """Detail (empty when optimal; the gap when a limit stopped the search)."""
        return self._raw.message

    @property
    def gravity(self) -> float:
        """m/s^2."""
        return self._raw.gravity

    @property
    def postures(self) -> Optional[str]:
        """Posture of every segment as a string such as ``"++--"``; None without trajectory."""
        return self._raw.postures

    @property
    def cost(self) -> Optional[float]:
        """Snap cost J; None without trajectory."""
        return self._raw.cost

    @property
    def switch_waypoints(self) -> List[int]:
        """Waypoints where the posture changes (free fall there)."""
        return list(self._raw.switch_waypoints)

    @property
    def knots(self) -> _np.ndarray:
        """Waypoint instants, s (empty without trajectory)."""
        return _np.asarray(self._raw.knots, dtype=float)

    @property
    def duration(self) -> Optional[float]:
        """Duration of the trajectory, s; None without trajectory."""
        return self._raw.duration

    def _block(self, name):
        if self._blocks is None:
            object.__setattr__(self, "_blocks", _json.loads(self._raw.blocks_json()))
        return self._blocks[name]

    @property
    def search(self) -> Dict:
        """The JSON's ``search`` block (method, sequences, nodes, qp_solves, ...)."""
        return dict(self._block("search"))

    @property
    def vehicle(self) -> Dict:
        """The JSON's ``vehicle`` block (mass, inertia, arm_length, k_f, k_m, max_rotor_speed)."""
        v = dict(self._block("vehicle"))
        v["inertia"] = list(v["inertia"])
        return v

    @property
    def checks(self) -> Optional[Dict]:
        """The JSON's ``checks`` block; None without trajectory."""
        c = self._block("checks")
        return None if c is None else dict(c)

    # -- trajectory ----------------------------------------------------------------------
    def sample(self, t: Union[float, Sequence[float], _np.ndarray]) -> Dict[str, _np.ndarray]:
        """The full state at ``t`` (a float, or a 1-D array of times in ``[0, duration]``).

        Returns a dict with the JSON's sample keys: for an array of n times, ``position``
        is (n, 3), ``quaternion`` (n, 4) as ``[w, x, y, z]``, ``thrust`` (n,), ``mode`` an
        array of labels such as ``"+N"``; for a float, one row (vectors (3,), scalars 0-d).
        Raises ``ValueError`` without trajectory or for a time outside ``[0, duration]``.
        """
        scalar = _np.ndim(t) == 0
        times = _np.atleast_1d(_np.asarray(t, dtype=float))
        if times.ndim != 1:
            raise ValueError(f"sample: expected a float or a 1-D array of times, got shape {times.shape}")
        flat, modes = self._raw.sample_flat(times.tolist())
        out = {}
        for key, width in SAMPLE_KEYS.items():
            if key == "mode":
                col = _np.asarray(modes, dtype=str)
            elif width is None:
                col = _np.asarray(flat[key], dtype=float)
            else:
                col = _np.asarray(flat[key], dtype=float).reshape(len(times), width)
            out[key] = col[0] if scalar else col
        return out

    def to_json(self, rate: float = 100) -> str:
        """Exactly the text of ``flipsnap solve --rate RATE`` (samples at ``rate`` Hz)."""
        return self._raw.to_json(float(rate))

    # -- pickling (through the JSON) -----------------------------------------------------
    def __reduce__(self):
        return (_plan_from_json, (self._raw.to_json(1.0),))

    def __eq__(self, other):
        if not isinstance(other, Plan):
            return NotImplemented
        return self._raw.to_json(1.0) == other._raw.to_json(1.0)

    __hash__ = None

    def __repr__(self):
        cost = "-" if self.cost is None else f"{self.cost:.6e}"
        return f"<flipsnap.Plan {self.problem}: {self.status} postures {self.postures or '-'} cost {cost}>"


def _plan_from_json(text: str) -> Plan:
    """The plan a CLI JSON text was written from (what unpickling calls)."""
    return Plan(_flipsnap.plan_from_json(text))


Plan.from_json = staticmethod(_plan_from_json)


def _keywords(search, threads, node_limit, time_limit):
    return dict(search=search, threads=int(threads), node_limit=node_limit, time_limit=time_limit)


def plan_file(path, search: Optional[str] = None, threads: int = 0,
              node_limit: Optional[int] = None, time_limit: Optional[float] = None) -> Plan:
    """Plans one problem file (TOML, format 1), as ``flipsnap solve`` does.

    ``search`` overrides the file's method (``"branch-and-bound"`` or ``"exhaustive"``);
    ``threads`` are the search's workers (0: all cores; the answer does not depend on it);
    ``node_limit`` / ``time_limit`` stop the search early (status ``limit_reached``).
    """
    return Plan(_flipsnap.plan_file(str(path), **_keywords(search, threads, node_limit, time_limit)))


def plan_toml(text: str, name: str = "problem", search: Optional[str] = None, threads: int = 0,
              node_limit: Optional[int] = None, time_limit: Optional[float] = None) -> Plan:
    """Plans a problem given as TOML text; ``name`` stands for the file name in errors."""
    return Plan(_flipsnap.plan_toml(text, name, **_keywords(search, threads, node_limit, time_limit)))


def plan_many(paths, jobs: int = 0, search: Optional[str] = None, errors: str = "raise") -> List:
    """Plans many files in parallel (Rust threads, ``jobs`` at once, 0: all cores).

    Returns the plans in input order. With ``errors="raise"`` the first failing file (in
    input order) raises its ``InputError`` / ``PlanError``; with ``errors="return"`` the
    exception object takes that file's place in the list.
    """
    if errors not in ("raise", "return"):
        raise ValueError(f"errors: expected 'raise' or 'return', got {errors!r}")
    results = _flipsnap.plan_many([str(p) for p in paths], int(jobs), search)
    out = []
    for r in results:
        if isinstance(r, BaseException):
            if errors == "raise":
                raise r
            out.append(r)
        else:
            out.append(Plan(r))
    return out
