"""examples/ray_batch.py on a local Ray (2 CPUs) writes flipsnap batch's summary.csv and
JSON files (seconds aside)."""

import importlib.util
import json
import os

import pytest

from conftest import PROBLEMS, ROOT, csv_without_seconds

ray = pytest.importorskip("ray", reason="Ray is not installed (pip install ray)")


def load_example():
    spec = importlib.util.spec_from_file_location("ray_batch", ROOT / "examples" / "ray_batch.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_ray_example_writes_the_batch_summary(cli, tmp_path):
    os.environ.setdefault("RAY_USAGE_STATS_ENABLED", "0")
    cli("batch", PROBLEMS, "--output-dir", tmp_path / "cli", check=0)
    example = load_example()
    try:
        text = example.plan_folder([PROBLEMS], tmp_path / "ray", num_cpus=2)
    finally:
        ray.shutdown()
    want = (tmp_path / "cli" / "summary.csv").read_text()
    assert (tmp_path / "ray" / "summary.csv").read_text() == text
    assert csv_without_seconds(text) == csv_without_seconds(want)
    assert csv_without_seconds(want) != want, "the seconds column was blanked"
    for f in sorted((tmp_path / "cli").glob("*.json")):
        a = json.loads(f.read_text())
        b = json.loads((tmp_path / "ray" / f.name).read_text())
        a["search"]["seconds"] = b["search"]["seconds"] = 0
        assert a == b, f.name


def test_example_helpers_match_the_cli_formats():
    example = load_example()
    assert example.rust_exp(10902.35096) == "1.090235096e4"
    assert example.rust_exp(1.5e-7) == "1.500000000e-7"
    assert example.csv_field('a,"b"') == '"a,""b"""'
    assert example.stems(["a/x.toml", "b/x.toml", "c/y.toml"]) == ["x", "x-2", "y"]
