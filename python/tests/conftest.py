"""Shared fixtures: the repository's shipped problems and the CLI built by `cargo build
--release` (or FLIPSNAP_BIN), the reference every binding answer is compared with."""

import os
import pathlib
import re
import subprocess

import pytest

ROOT = pathlib.Path(__file__).resolve().parents[2]
PROBLEMS = ROOT / "problems"
SHIPPED = sorted(PROBLEMS.glob("*.toml"))


def cli_path():
    path = pathlib.Path(os.environ.get("FLIPSNAP_BIN", ROOT / "target" / "release" / "flipsnap"))
    if not path.exists():
        pytest.fail(f"the flipsnap CLI is not built at {path}: run `cargo build --release` "
                    "(or set FLIPSNAP_BIN)")
    return path


@pytest.fixture(scope="session")
def cli():
    path = cli_path()

    def run(*args, check=None):
        r = subprocess.run([str(path), *map(str, args)], capture_output=True, text=True)
        if check is not None:
            assert r.returncode == check, f"{args}: exit {r.returncode}\n{r.stderr}"
        return r

    return run


SECONDS = re.compile(r'"seconds": [-+0-9.eE]+')


def without_seconds(text):
    """The JSON text with the wall-clock `search.seconds` value blanked."""
    return SECONDS.sub('"seconds": 0', text)


CSV_SECONDS = re.compile(r"^([^,]*,[^,]*,[^,]*,[^,]*,[^,]*,[^,]*),[0-9.]+,", re.M)


def csv_without_seconds(text):
    """summary.csv with the `seconds` column blanked."""
    return CSV_SECONDS.sub(r"\1,0,", text)
