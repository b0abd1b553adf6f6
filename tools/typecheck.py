"""Type check of the package against a recorded baseline (a ratchet).

``python tools/typecheck.py`` runs mypy on ``torch_it2pf`` (settings in ``pyproject.toml``) and
compares the number of errors in every file with ``tools/mypy_baseline.json``: a file with more
errors than its baseline fails the check and its errors are printed; fewer is fine (lower the
baseline with ``--update``). The baseline documents where the typing debt is; new code is held
to zero new errors.
"""

import argparse
import json
import re
import subprocess
import sys
from collections import Counter
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
BASELINE = ROOT / "tools" / "mypy_baseline.json"
_ERROR = re.compile(r"^(?P<file>[^:\n]+\.py):\d+: error: ")


def mypy_errors() -> list[str]:
    """mypy's error lines for the package (it exits 1 when there are any)."""
    result = subprocess.run(
        [sys.executable, "-m", "mypy", "torch_it2pf"], cwd=ROOT, capture_output=True, text=True
    )
    if result.returncode not in (0, 1):
        raise SystemExit(f"mypy failed to run:\n{result.stdout}{result.stderr}")
    return [line for line in result.stdout.splitlines() if _ERROR.match(line)]


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--update", action="store_true", help="rewrite the baseline")
    args = parser.parse_args()
    errors = mypy_errors()
    counts = Counter(_ERROR.match(line)["file"] for line in errors)
    if args.update:
        BASELINE.write_text(json.dumps(dict(sorted(counts.items())), indent=1) + "\n")
        print(f"baseline: {sum(counts.values())} errors in {len(counts)} files")
        return 0
    baseline = json.loads(BASELINE.read_text())
    worse = {f: n for f, n in counts.items() if n > baseline.get(f, 0)}
    for line in errors:
        if _ERROR.match(line)["file"] in worse:
            print(line)
    print(
        f"mypy: {sum(counts.values())} errors (baseline {sum(baseline.values())}); "
        f"{len(worse)} file(s) above their baseline"
    )
    return 1 if worse else 0


if __name__ == "__main__":
    raise SystemExit(main())
