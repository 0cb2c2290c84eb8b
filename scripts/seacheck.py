"""What the cross-check scripts share (crosscheck.py, crosscheck_design.py, crosscheck_ident.py):
the CLI under test (the first argument, default target/release/sea), running it, and the tally
of named checks with the closing line `N passed, N failed` and the exit status."""

import json
import subprocess
import sys

SEA = sys.argv[1] if len(sys.argv) > 1 else "target/release/sea"
_tally = {"passed": 0, "failed": 0}


def check(name, ok, detail):
    """Prints one check's outcome and counts it."""
    print(f"{'ok  ' if ok else 'FAIL'} {name}: {detail}")
    _tally["passed" if ok else "failed"] += 1


def sea(*args):
    """`sea ARGS`' stdout (a non-zero exit raises)."""
    return subprocess.run([SEA, *args], check=True, capture_output=True, text=True).stdout


def sea_json(*args):
    """`sea ARGS`' stdout parsed as JSON."""
    return json.loads(sea(*args))


def finish():
    """Prints the closing line and exits: status 1 if any check failed."""
    print(f"\n{_tally['passed']} passed, {_tally['failed']} failed")
    sys.exit(1 if _tally["failed"] else 0)
