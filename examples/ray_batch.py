"""Plan a folder of problem files on a Ray cluster and write what `flipsnap batch` writes:
one NAME.json per problem and summary.csv (the same text, seconds aside).

    python examples/ray_batch.py problems --output-dir out-ray                  # local Ray
    python examples/ray_batch.py problems --output-dir out-ray --address auto   # a cluster

Every problem is one Ray task (`flipsnap.plan_file`, one search thread); a `Plan` travels
back pickled through its JSON, so the driver writes the same trajectory files.
"""

import argparse
import os
import pathlib
import sys
import time

import flipsnap

HEADER = "name,status,postures,cost,sequences,qp_solves,seconds,message\n"


def collect(paths):
    """Every *.toml under the paths, sorted, without duplicates (as `flipsnap batch`)."""
    files = set()
    for p in map(pathlib.Path, paths):
        if p.is_dir():
            files.update(str(f) for f in p.rglob("*.toml") if f.is_file())
        elif p.is_file():
            files.add(str(p))
        else:
            raise SystemExit(f"{p}: no such file or folder")
    return sorted(files)


def stems(files):
    """Output stems made unique with -2, -3, ... in input order (as `flipsnap batch`)."""
    seen, out = {}, []
    for f in files:
        stem = pathlib.Path(f).stem or "problem"
        seen[stem] = seen.get(stem, 0) + 1
        out.append(stem if seen[stem] == 1 else f"{stem}-{seen[stem]}")
    return out


def csv_field(s):
    if any(c in s for c in ',"\n\r'):
        return '"' + s.replace('"', '""') + '"'
    return s


def rust_exp(x):
    """Rust's `{:.9e}`: 1.090235096e4 (Python writes 1.090235096e+04)."""
    mantissa, exponent = f"{x:.9e}".split("e")
    return f"{mantissa}e{int(exponent)}"


def row(stem, result, seconds):
    """One summary.csv line for a Plan or the exception planning raised."""
    if isinstance(result, flipsnap.InputError):
        fields = [stem, "invalid", "", "", "", "", result.message]
    elif isinstance(result, BaseException):
        fields = [stem, "error", "", "", "", "", str(result)]
    else:
        p = result
        search = p.search
        fields = [p.problem, p.status, p.postures or "", "" if p.cost is None else rust_exp(p.cost),
                  str(search["sequences"]), str(search["qp_solves"]), p.message]
    name, status, postures, cost, sequences, qp_solves, message = fields
    return ",".join([csv_field(name), csv_field(status), csv_field(postures), cost, sequences,
                     qp_solves, f"{seconds:.6f}", csv_field(message)]) + "\n"


def plan_folder(paths, output_dir, address=None, num_cpus=None, rate=100.0, search=None):
    """Plans every problem under `paths` as Ray tasks; writes NAME.json and summary.csv into
    `output_dir`. Returns the summary text."""
    import ray

    files = collect(paths)
    names = stems(files)
    if not ray.is_initialized():
        if address:
            ray.init(address=address)
        else:
            ray.init(num_cpus=num_cpus, include_dashboard=False)

    @ray.remote(num_cpus=1)
    def plan_task(path):
        start = time.perf_counter()
        try:
            result = flipsnap.plan_file(path, search=search, threads=1)
        except (flipsnap.InputError, flipsnap.PlanError) as e:
            result = e
        return result, time.perf_counter() - start

    results = ray.get([plan_task.remote(f) for f in files])
    out = pathlib.Path(output_dir)
    out.mkdir(parents=True, exist_ok=True)
    text = HEADER
    for stem, (result, seconds) in zip(names, results):
        if isinstance(result, flipsnap.Plan):
            (out / f"{stem}.json").write_text(result.to_json(rate))
        text += row(stem, result, seconds)
    (out / "summary.csv").write_text(text)
    return text


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("paths", nargs="+", help="problem files and folders (*.toml, recursive)")
    ap.add_argument("--output-dir", required=True)
    ap.add_argument("--address", default=os.environ.get("RAY_ADDRESS"),
                    help="Ray cluster address (e.g. auto, ray://head:10001); local Ray when absent")
    ap.add_argument("--num-cpus", type=int, default=None, help="CPUs of the local Ray")
    ap.add_argument("--rate", type=float, default=100.0, help="sample rate of the JSON, Hz")
    ap.add_argument("--search", choices=["branch-and-bound", "exhaustive"], default=None)
    a = ap.parse_args(argv)
    text = plan_folder(a.paths, a.output_dir, a.address, a.num_cpus, a.rate, a.search)
    rows = text.splitlines()[1:]
    print(f"{len(rows)} problems planned on Ray; table: {a.output_dir}/summary.csv", file=sys.stderr)
    print(text, end="")


if __name__ == "__main__":
    main()
