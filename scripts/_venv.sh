# Sourced by run-main and run-tests: create .venv and install quadlink with its dev extra, and the
# example plug-in law (examples/pd-law: the tests fly it), once per change of pyproject.toml.
# Needs only python3 (>= 3.11) and pip.
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
venv="$root/.venv"
py="${PYTHON:-python3}"
stamp="$venv/.quadlink-installed"
# Reinstall when pyproject.toml or constraints.txt changes (pyproject.toml lists every package
# the editable install maps).
want="$(cat "$root/pyproject.toml" "$root/constraints.txt" "$root/examples/pd-law/pyproject.toml" \
  | sha256sum | cut -d' ' -f1)"
if [ ! -x "$venv/bin/python" ]; then
  "$py" -m venv "$venv"
fi
if [ ! -f "$stamp" ] || [ "$(cat "$stamp")" != "$want" ]; then
  "$venv/bin/python" -m pip install --quiet --upgrade pip
  "$venv/bin/python" -m pip install --quiet -c "$root/constraints.txt" -e "$root[dev]"
  "$venv/bin/python" -m pip install --quiet --no-deps -e "$root/examples/pd-law"
  echo "$want" > "$stamp"
fi
export PATH="$venv/bin:$PATH"
cd "$root"
