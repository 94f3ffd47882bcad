"""Run every benchmark: `python -m benchmarks [name ...]` (names: bench_<name>.py)."""

from __future__ import annotations

import importlib
import pkgutil
import sys
from pathlib import Path

from benchmarks.common import Report


def main(argv: list[str]) -> int:
    here = Path(__file__).parent
    names = sorted(m.name for m in pkgutil.iter_modules([str(here)]) if m.name.startswith("bench_"))
    wanted = [f"bench_{a}" if not a.startswith("bench_") else a for a in argv]
    missing = set(wanted) - set(names)
    if missing:
        print(f"benchmarks: unknown benchmark(s) {sorted(missing)}; have {names}", file=sys.stderr)
        return 2
    report = Report()
    for name in wanted or names:
        print(f"[{name[6:]}]", flush=True)
        importlib.import_module(f"benchmarks.{name}").bench(report)
    missed = [line.name for line in report.lines if line.ok is False]
    print(f"{len(report.lines)} figures, {len(missed)} targets missed", flush=True)
    return 1 if missed else 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
