"""The bindings give the CLI's answers: status, postures, cost, the JSON text, the samples,
the input errors; in threads and through pickle."""

import json
import pickle
import threading

import numpy as np
import pytest

import flipsnap
from conftest import PROBLEMS, SHIPPED, without_seconds

assert len(SHIPPED) >= 10, "the shipped problems were not found"


@pytest.fixture(scope="module")
def cli_json(cli, tmp_path_factory):
    """The CLI's JSON text of every shipped problem (`flipsnap solve`, default rate)."""
    out = tmp_path_factory.mktemp("cli")
    texts = {}
    for path in SHIPPED:
        target = out / f"{path.stem}.json"
        r = cli("solve", path, "--output", target)
        assert r.returncode in (0, 1), r.stderr
        texts[path.stem] = target.read_text()
    return texts


@pytest.fixture(scope="module")
def plans():
    return {p.stem: flipsnap.plan_file(p) for p in SHIPPED}


@pytest.mark.parametrize("path", SHIPPED, ids=lambda p: p.stem)
def test_plan_file_gives_the_cli_answer(path, plans, cli_json):
    plan = plans[path.stem]
    ref = json.loads(cli_json[path.stem])
    assert plan.status == ref["status"]
    assert plan.problem == ref["problem"]
    if ref["postures"]:
        assert plan.postures == "".join(ref["postures"])
        assert plan.cost == ref["cost"]
        assert plan.switch_waypoints == ref["switch_waypoints"]
        assert plan.duration == pytest.approx(ref["segments"][-1]["start"] + ref["segments"][-1]["duration"], abs=1e-12)
        assert plan.checks == ref["checks"]
    else:
        assert plan.postures is None and plan.cost is None and plan.duration is None
    search = dict(ref["search"])
    got = plan.search
    assert set(got) == set(search)
    got.pop("seconds"), search.pop("seconds")
    assert got == search
    assert plan.vehicle == ref["vehicle"]
    assert without_seconds(plan.to_json()) == without_seconds(cli_json[path.stem])


def test_to_json_rate_is_the_cli_rate(cli, tmp_path, plans):
    target = tmp_path / "a.json"
    cli("solve", PROBLEMS / "exp3-window.toml", "--rate", "37", "--output", target, check=0)
    assert without_seconds(plans["exp3-window"].to_json(rate=37)) == without_seconds(target.read_text())
    with pytest.raises(flipsnap.InputError) as e:
        plans["exp3-window"].to_json(rate=0)
    assert e.value.key == "rate"


def _close(a, b, tol=1e-12):
    a, b = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
    assert a.shape == b.shape
    scale = np.maximum(1.0, np.abs(b))
    assert np.all(np.abs(a - b) <= tol * scale), np.max(np.abs(a - b) / scale)


@pytest.mark.parametrize("stem", ["exp1a-mid-switch", "exp2-agile", "gallery-long-tour"])
def test_sample_matches_the_json_samples(stem, plans, cli_json):
    plan, ref = plans[stem], json.loads(cli_json[stem])["samples"]
    t = np.asarray(ref["t"])
    s = plan.sample(t)
    assert set(s) == set(ref) - {"rate_hz"}
    for key, col in ref.items():
        if key == "rate_hz":
            continue
        if key == "mode":
            assert list(s[key]) == col
        else:
            _close(s[key], col)
    # One instant as a float: one row of the same.
    i = len(t) // 3
    one = plan.sample(float(t[i]))
    assert one["position"].shape == (3,) and one["quaternion"].shape == (4,)
    _close(one["rotor_speeds"], ref["rotor_speeds"][i])
    assert one["mode"] == ref["mode"][i]


def test_sample_rejects_times_outside_the_trajectory(plans):
    plan = plans["exp1a-mid-switch"]
    for bad in (-0.1, plan.duration + 0.1, float("nan")):
        with pytest.raises(ValueError, match="sample"):
            plan.sample([0.0, bad])
    with pytest.raises(ValueError, match="no trajectory"):
        plans["gallery-infeasible"].sample(0.0)


def test_plan_toml_and_keywords_are_the_files():
    path = PROBLEMS / "exp1-search.toml"
    a = flipsnap.plan_file(path, search="exhaustive", threads=2)
    b = flipsnap.plan_toml(path.read_text(), name=str(path), search="exhaustive")
    assert a.search["method"] == "exhaustive"
    assert without_seconds(a.to_json()) == without_seconds(b.to_json())
    c = flipsnap.plan_file(path)
    assert (c.postures, c.cost) == (a.postures, a.cost)
    assert c.search["method"] == "branch-and-bound"
    # A node limit that stops the search before any flyable sequence: no answer (status
    # `error`), a PlanError; without it the same file is optimal.
    with pytest.raises(flipsnap.PlanError, match="limit"):
        flipsnap.plan_file(PROBLEMS / "gallery-long-tour.toml", node_limit=5, threads=1)
    assert flipsnap.plan_file(PROBLEMS / "gallery-long-tour.toml", threads=1).status == "optimal"
    with pytest.raises(flipsnap.InputError) as e:
        flipsnap.plan_file(path, search="greedy")
    assert e.value.key == "search"


def test_plan_many_is_plan_file_in_order():
    many = flipsnap.plan_many(SHIPPED, jobs=2)
    assert [p.problem for p in many] == [flipsnap.plan_file(p).problem for p in SHIPPED]
    for path, plan in zip(SHIPPED, many):
        one = flipsnap.plan_file(path, threads=1)
        assert (plan.status, plan.postures, plan.cost) == (one.status, one.postures, one.cost)
    mixed = flipsnap.plan_many([SHIPPED[0], PROBLEMS / "missing.toml"], errors="return")
    assert isinstance(mixed[0], flipsnap.Plan) and isinstance(mixed[1], flipsnap.InputError)
    with pytest.raises(flipsnap.InputError):
        flipsnap.plan_many([SHIPPED[0], PROBLEMS / "missing.toml"])


# ---------------------------------------------------------------------------------------
# Bad inputs: cases of the Rust suite (tests/format.rs), each with the key it names. The
# error must be InputError, with that key, and the very message the CLI prints.

HEAD = """format = 1
[timing]
nominal_speed = 2.0
[[waypoints]]
position = [0.0, 0.0, 0.0]
[[waypoints]]
position = [0.0, 2.0, 1.0]
[[waypoints]]
position = [0.0, 4.0, 0.0]
"""


def _top(t):
    return HEAD.replace("format = 1\n", "format = 1\n" + t, 1)


BAD = [
    (HEAD.replace("format = 1\n", ""), "format"),
    (HEAD.replace("format = 1", "format = 2"), "format"),
    (HEAD.replace("format = 1", 'format = "1"'), "format"),
    (HEAD + "colour = 1\n", "waypoints[2].colour"),
    ("colour = 1\n" + HEAD, "colour"),
    (HEAD + "[vehicle]\nmas = 0.1\n", "vehicle.mas"),
    (HEAD.replace("nominal_speed = 2.0", "nominal_speed = 2.0\nspeed = 1"), "timing.speed"),
    (HEAD + '[modes]\nsearh = "exhaustive"\n', "modes.searh"),
    (_top('gravity = "9.81"\n'), "gravity"),
    (HEAD + "[vehicle]\ninertia = 3\n", "vehicle.inertia"),
    (HEAD.replace("position = [0.0, 2.0, 1.0]", 'position = [0.0, "two", 1.0]'), "waypoints[1].position[1]"),
    (HEAD + '[modes]\npostures = "+-"\n', "modes.postures"),
    (_top("modes = 3\n"), "modes"),
    (HEAD + "[vehicle]\nmass = [0.1\n", "vehicle.mass"),
    ("format = 1\n[timing]\nnominal_speed = 1\n", "waypoints"),
    (HEAD.replace("position = [0.0, 2.0, 1.0]", "position = [0.0, 2.0]"), "waypoints[1].position"),
    (HEAD.replace("position = [0.0, 2.0, 1.0]", "position = [0.0, 2.0, nan]"), "waypoints[1].position"),
    (HEAD + '[modes]\npostures = ["+", "-", "+", "-"]\n', "modes.postures"),
    (HEAD + "[vehicle]\nmass = -1.0\n", "vehicle.mass"),
]


@pytest.mark.parametrize("case", range(len(BAD)))
def test_bad_input_raises_input_error_with_the_key(case, cli, tmp_path):
    text, key = BAD[case]
    path = tmp_path / "case.toml"
    path.write_text(text)
    with pytest.raises(flipsnap.InputError) as info:
        flipsnap.plan_file(path)
    e = info.value
    assert isinstance(e, ValueError)
    assert key in e.key, (e.key, key)
    assert e.file == str(path)
    # The same message as the CLI, which exits with status 2.
    r = cli("solve", path)
    assert r.returncode == 2
    assert r.stderr.strip() == f"flipsnap: {e}"
    with pytest.raises(flipsnap.InputError) as again:
        flipsnap.plan_toml(text, name=str(path))
    assert (again.value.key, again.value.line, str(again.value)) == (e.key, e.line, str(e))


def test_unreadable_file_is_an_input_error():
    with pytest.raises(flipsnap.InputError, match="cannot read") as e:
        flipsnap.plan_file(PROBLEMS / "no-such-problem.toml")
    assert e.value.file.endswith("no-such-problem.toml")


def test_errors_pickle():
    with pytest.raises(flipsnap.InputError) as e:
        flipsnap.plan_toml(HEAD + "[vehicle]\nmas = 0.1\n")
    back = pickle.loads(pickle.dumps(e.value))
    assert type(back) is flipsnap.InputError and back.key == e.value.key and str(back) == str(e.value)


# ---------------------------------------------------------------------------------------
# Threads and pickling.


def test_four_threads_give_the_same_answers(plans):
    stems = ["exp1-search", "gallery-long-tour", "gallery-two-switches", "exp3-window-search"]
    expected = {s: without_seconds(plans[s].to_json(rate=10)) for s in stems}
    results, errors = {}, []

    def work(stem):
        try:
            for _ in range(2):
                p = flipsnap.plan_file(PROBLEMS / f"{stem}.toml", threads=1)
                results.setdefault(stem, []).append(without_seconds(p.to_json(rate=10)))
        except Exception as exc:  # pragma: no cover - reported below
            errors.append(exc)

    threads = [threading.Thread(target=work, args=(s,)) for s in stems]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    assert not errors
    for s in stems:
        assert results[s] == [expected[s]] * 2


@pytest.mark.parametrize("stem", ["exp1a-mid-switch", "gallery-long-tour", "gallery-infeasible", "gallery-not-flyable"])
def test_plan_survives_pickle_unchanged(stem, plans):
    plan = plans[stem]
    back = pickle.loads(pickle.dumps(plan))
    twice = pickle.loads(pickle.dumps(back))
    for p in (back, twice):
        assert type(p) is flipsnap.Plan
        assert (p.status, p.postures, p.cost, p.message) == (plan.status, plan.postures, plan.cost, plan.message)
        assert p.search == plan.search and p.vehicle == plan.vehicle
        for rate in (100, 37):
            assert p.to_json(rate) == plan.to_json(rate)
        if plan.duration is not None:
            t = np.linspace(0, plan.duration, 57)
            a, b = p.sample(t), plan.sample(t)
            for k in a:
                assert np.array_equal(a[k], b[k]), k


# ---------------------------------------------------------------------------------------
# Every bad file of the Rust suite (tests/data/bad/manifest.toml): the same key and line.

BAD_DIR = PROBLEMS.parent / "tests" / "data" / "bad"


def _manifest():
    try:
        import tomllib
    except ImportError:  # Python < 3.11
        pytest.skip("tomllib needs Python >= 3.11")
    return tomllib.loads((BAD_DIR / "manifest.toml").read_text())["case"]


def test_every_bad_file_of_the_rust_suite_raises_input_error_with_its_key():
    cases = _manifest()
    assert len(cases) > 100
    for case in cases:
        path = BAD_DIR / case["file"]
        with pytest.raises(flipsnap.InputError) as info:
            flipsnap.plan_file(path)
        e = info.value
        assert e.key == case["key"], (case["file"], e.key)
        assert e.line == case.get("line"), (case["file"], e.line)
        assert case["message"] in str(e), (case["file"], str(e))
        assert e.file == str(path)
