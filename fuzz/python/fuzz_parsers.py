"""Long-running hypothesis campaign over srvo's file parsers (run by hand, not in CI).

    nice -n 10 .venv/bin/python fuzz/python/fuzz_parsers.py --minutes 10

Runs each ``check_*`` of ``tests/reliability/test_parser_properties.py`` in turn, in batches of
hypothesis examples (mixed token soup, unicode text and raw bytes), until the time is up, and
prints the executions per parser. Any exception other than srvo's own error is a finding:
hypothesis shrinks it and the script exits non-zero with the minimal input.
"""

from __future__ import annotations

import argparse
import importlib.util
import sys
import time
from collections.abc import Callable
from pathlib import Path

from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

ROOT = Path(__file__).resolve().parents[2]
_spec = importlib.util.spec_from_file_location(
    "parser_properties", ROOT / "tests" / "reliability" / "test_parser_properties.py"
)
assert _spec is not None and _spec.loader is not None
props = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(props)


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--minutes", type=float, default=10.0)
    parser.add_argument("--batch", type=int, default=2000)
    args = parser.parse_args()
    counts = dict.fromkeys(props.CHECKS, 0)
    deadline = time.monotonic() + 60.0 * args.minutes
    batch = settings(
        max_examples=args.batch,
        deadline=None,
        database=None,
        suppress_health_check=list(HealthCheck),
    )

    def campaign(name: str) -> Callable[[], None]:
        check = props.CHECKS[name]

        @batch
        @given(text=st.one_of(props._TEXT, st.binary(max_size=400)))
        def run(text: str | bytes) -> None:
            counts[name] += 1
            check(text)

        return run  # type: ignore[no-any-return]

    runs = {name: campaign(name) for name in props.CHECKS}
    while time.monotonic() < deadline:
        for run in runs.values():
            run()
            if time.monotonic() >= deadline:
                break
    total = sum(counts.values())
    for name, n in counts.items():
        print(f"{name}: {n} executions")
    print(f"total: {total} executions in {args.minutes:g} min, 0 failures")
    return 0


if __name__ == "__main__":
    sys.exit(main())
