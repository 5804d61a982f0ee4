#!/usr/bin/env bash
# Route-quality benchmark (issue #13): terraplan vs the independent reference
# (bench/route-reference). Makes the reference's venv on first use.
#   bench/route-quality.sh [OUT_DIR] [extra args of route-quality.py]
set -euo pipefail
here="$(cd "$(dirname "$0")" && pwd)"
out="${1:-$here/../target/route-quality}"
shift || true
[ -x "$here/route-reference/.venv/bin/python" ] || bash "$here/route-reference/setup-venv"
exec "$here/route-reference/.venv/bin/python" "$here/route-quality.py" --out "$out" "$@"
