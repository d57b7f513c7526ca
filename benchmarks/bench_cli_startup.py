"""How long the command line takes to answer ``--help`` (run on demand, not in CI).

    python benchmarks/bench_cli_startup.py [SOURCE_TREE ...] [--repeats N]

Runs ``scalingrheo fit --help`` N times (default 5) in a new interpreter with each source tree first
on the path (default: this checkout), alternating the trees in every round so that they see the
same load, and prints the median wall and CPU time of each. Give an older checkout (e.g. one made
with ``git archive COMMIT | tar -x -C DIR``) to compare side by side.
"""

from __future__ import annotations

import argparse
import os
import resource
import statistics
import subprocess
import sys
import time
from pathlib import Path

ENTRY = "import sys; from scalingrheo.cli import main; sys.exit(main())"


def one_run(tree: Path) -> tuple[float, float]:
    """Wall and CPU seconds of ``scalingrheo fit --help`` with ``tree`` first on the path."""
    env = dict(os.environ, PYTHONPATH=str(tree), MPLBACKEND="Agg")
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    start = time.perf_counter()
    # cwd outside every tree: ``python -c`` puts the working directory first on the path
    subprocess.run([sys.executable, "-c", ENTRY, "fit", "--help"], env=env, cwd="/", check=True,
                   stdout=subprocess.DEVNULL)
    wall = time.perf_counter() - start
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    return wall, (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("trees", nargs="*", type=Path, default=[Path(__file__).resolve().parent.parent])
    parser.add_argument("--repeats", type=int, default=5)
    args = parser.parse_args()
    times: dict[Path, list[tuple[float, float]]] = {t: [] for t in args.trees}
    for _ in range(args.repeats):
        for tree in args.trees:
            times[tree].append(one_run(tree.resolve()))
    print(f"load average {os.getloadavg()[0]:.1f}; median of {args.repeats} runs of `scalingrheo fit --help`")
    for tree, runs in times.items():
        print(f"{tree}: wall {statistics.median(w for w, _ in runs):.2f} s, CPU {statistics.median(c for _, c in runs):.2f} s")


if __name__ == "__main__":
    main()
