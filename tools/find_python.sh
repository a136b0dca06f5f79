#!/usr/bin/env bash
# Print the path of a Python interpreter of version $1 (e.g. 3.11), preferring pyenv's; fail clearly.
set -euo pipefail
want="$1"
if command -v pyenv >/dev/null 2>&1; then
  root="$(pyenv root)"
  for d in $(ls -d "$root"/versions/"$want".* 2>/dev/null | sort -V -r); do
    if [ -x "$d/bin/python3" ]; then echo "$d/bin/python3"; exit 0; fi
  done
fi
if command -v "python$want" >/dev/null 2>&1; then command -v "python$want"; exit 0; fi
if command -v python3 >/dev/null 2>&1 && python3 -c "import sys; sys.exit(0 if '%d.%d' % sys.version_info[:2] == '$want' else 1)"; then
  command -v python3; exit 0
fi
echo "error: Python $want is needed but was not found (install it with 'pyenv install $want' or your package manager)" >&2
exit 1
