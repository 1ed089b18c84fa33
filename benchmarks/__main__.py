"""``python -m benchmarks run [--device cpu|cuda|all] [--quick]``: the benchmark suite (see suite.py)."""

import sys

from .suite import main

if __name__ == "__main__":
    argv = sys.argv[1:]
    if not argv or argv[0] != "run":
        sys.exit("usage: python -m benchmarks run [--device cpu|cuda|all] [--quick] [--out DIR]")
    main(argv[1:])
