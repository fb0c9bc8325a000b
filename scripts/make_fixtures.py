"""Regenerate the rendered fixtures in ``fixtures/<name>/`` (scene.toml + stack.h5).

A command line over :mod:`geomtrack.synth.fixtures`, which holds the set (names,
scenes, what each covers) and writes one fixture; running this again rewrites them,
frames bit for bit, truth to within a few ulp (CPU-dependent last bits of libm), as
``tests/test_fixtures.py`` checks. It also writes ``README.md`` in the
output folder, the table of the set with its frames and sizes, when that folder holds
every fixture (``--only`` into a new folder writes no README).

Usage::

    python scripts/make_fixtures.py [--out fixtures] [--only NAME ...] [--list]
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

# The fixtures are made by this tree's code, not by an installed geomtrack.
sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from geomtrack.synth.fixtures import (FIXTURES, holds_every_fixture,  # noqa: E402
                                      write_fixture, write_readme)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", default=str(Path(__file__).resolve().parent.parent / "fixtures"))
    ap.add_argument("--only", nargs="+", choices=sorted(FIXTURES), metavar="NAME")
    ap.add_argument("--list", action="store_true", help="list the fixtures and exit")
    ap.add_argument("--progress", action="store_true")
    args = ap.parse_args(argv)
    if args.list:
        for name, fx in FIXTURES.items():
            print(f"{name:18s} {fx.description}")
        return 0
    total = 0
    for name in args.only or FIXTURES:
        folder = write_fixture(name, args.out, progress=args.progress)
        size = sum(p.stat().st_size for p in folder.iterdir())
        total += size
        print(f"{name:18s} {size / 1e6:7.2f} MB  {folder}", flush=True)
    if not args.only:
        print(f"{'total':18s} {total / 1e6:7.2f} MB")
    # The README is the table of the whole set: written where the set is complete
    # (--only into the set's own folder rewrites it), not beside a part of it.
    if holds_every_fixture(args.out):
        write_readme(args.out)
    else:
        print(f"no README.md written: {args.out} does not hold every fixture")
    return 0


if __name__ == "__main__":
    sys.exit(main())
