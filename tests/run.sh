#!/usr/bin/env bash
# The test suite, as CI runs it: a Python virtual environment with Mitsuba 3 for the
# cross-check against an independent renderer (tests/mitsuba.rs), then `cargo test --release`.
# Needs cargo, python3 (with venv) and Chromium (tests/view.rs; or DIBL_CHROMIUM=path); on
# Debian, missing Python pieces and Chromium are installed.
set -euo pipefail
cd "$(dirname "$0")/.."
venv=target/test-venv
if ! python3 -m venv --help >/dev/null 2>&1 || ! python3 -c "import ensurepip" >/dev/null 2>&1; then
    if command -v apt-get >/dev/null; then
        apt-get update -qq && apt-get install -y -qq python3 python3-venv >/dev/null
    fi
fi
# The browser tests/view.rs loads the preview page in (headless).
if ! command -v chromium >/dev/null && [ -z "${DIBL_CHROMIUM:-}" ] && command -v apt-get >/dev/null; then
    apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq chromium >/dev/null
fi
if [ ! -x "$venv/bin/python" ]; then
    python3 -m venv "$venv"
fi
"$venv/bin/python" -m pip install -q -r tests/requirements.txt
export DIBL_PYTHON="$PWD/$venv/bin/python"
cargo test --release "$@"
