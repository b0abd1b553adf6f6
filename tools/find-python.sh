#!/usr/bin/env bash
# Print the path of a Python >= 3.12 interpreter (lerobot 0.6 needs it), or fail with a hint.
# Looks at $PYTHON, python3.12/python3.13/python3 on PATH, then pyenv and uv installs.
set -u
ok() { "$@" -c 'import sys; sys.exit(0 if (3, 12) <= sys.version_info[:2] < (3, 14) else 1)' >/dev/null 2>&1; }
try() { if ok "$1"; then "$1" -c 'import sys; print(sys.executable)'; exit 0; fi; }
[ -n "${PYTHON:-}" ] && try "$PYTHON"
for name in python3.12 python3.13 python3; do
  command -v "$name" >/dev/null 2>&1 && try "$(command -v "$name")"
done
if command -v pyenv >/dev/null 2>&1; then
  root=$(pyenv root)
  for v in $(pyenv versions --bare 2>/dev/null | grep -E '^3\.1[23](\.[0-9]+)?$' | sort -V); do
    try "$root/versions/$v/bin/python"
  done
fi
if command -v uv >/dev/null 2>&1; then
  p=$(uv python find '>=3.12,<3.14' 2>/dev/null) && try "$p"
fi
echo "error: no Python 3.12 or 3.13 found; install one (pyenv install 3.12, uv python install 3.12) or set PYTHON=/path/to/python3.12" >&2
exit 1
