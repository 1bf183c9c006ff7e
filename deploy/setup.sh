#!/usr/bin/env bash
# Installs everything the project needs on a fresh machine with Python 3.11:
# the system libraries for offscreen MuJoCo rendering (EGL, Mesa) when they are
# missing, a virtual environment in .venv, and the project with its dependencies.
#
#   bash deploy/setup.sh          # runtime only
#   bash deploy/setup.sh --test   # plus the test tools (pytest, hypothesis, grpcio-tools, ruff,
#                                 # the docs site's MkDocs and Playwright, and Chromium for it,
#                                 # and Prometheus for the monitoring test)
set -euo pipefail
cd "$(dirname "$0")/.."

extras=""
[ "${1:-}" = "--test" ] && extras="[test]"

# Offscreen rendering needs libEGL and Mesa's software drivers (MUJOCO_GL=egl).
if ! ldconfig -p 2>/dev/null | grep -q 'libEGL.so.1'; then
  if command -v apt-get >/dev/null 2>&1 && [ "$(id -u)" = 0 ]; then
    echo "setup: installing EGL/Mesa for offscreen rendering" >&2
    apt-get update -qq
    DEBIAN_FRONTEND=noninteractive apt-get install -y -qq libegl1 libegl-mesa0 libgl1-mesa-dri libgles2 >/dev/null
  else
    echo "setup: libEGL is missing; install your system's libegl1 and Mesa drivers" \
         "(Debian: apt-get install libegl1 libegl-mesa0 libgl1-mesa-dri) to render frames" >&2
  fi
fi

# The docs tests open the built site in Chromium (tests/docs/test_site_browser.py drives the
# system's binary; Playwright never downloads one).
if [ -n "$extras" ] && ! command -v chromium-headless-shell >/dev/null 2>&1 \
   && ! command -v chromium >/dev/null 2>&1; then
  if command -v apt-get >/dev/null 2>&1 && [ "$(id -u)" = 0 ]; then
    echo "setup: installing chromium-headless-shell for the docs site's browser test" >&2
    apt-get update -qq
    DEBIAN_FRONTEND=noninteractive apt-get install -y -qq chromium-headless-shell >/dev/null
  else
    echo "setup: Chromium is missing; the docs site's browser test will be skipped until it" \
         "is installed (Debian: apt-get install chromium-headless-shell; or set CHROMIUM" \
         "to a Chromium binary)" >&2
  fi
fi

# The monitoring test scrapes a live run with a real Prometheus (tests/deploy/test_prometheus_queries.py).
if [ -n "$extras" ] && ! command -v prometheus >/dev/null 2>&1; then
  if command -v apt-get >/dev/null 2>&1 && [ "$(id -u)" = 0 ]; then
    echo "setup: installing prometheus for the monitoring test" >&2
    apt-get update -qq
    DEBIAN_FRONTEND=noninteractive apt-get install -y -qq prometheus >/dev/null \
      || echo "setup: apt-get could not install prometheus; the monitoring test will be skipped" >&2
  else
    echo "setup: prometheus is missing; the monitoring test will be skipped until it is" \
         "installed (Debian: apt-get install prometheus)" >&2
  fi
fi

python=${PYTHON:-python3.11}
command -v "$python" >/dev/null 2>&1 || python=python3
"$python" -c 'import sys; assert sys.version_info[:2] == (3, 11), "Python 3.11 is needed"'
[ -x .venv/bin/python ] || "$python" -m venv .venv
.venv/bin/python -m pip install -q --upgrade pip >/dev/null
# torch is pinned in pyproject.toml; the build is the index's: PyPI's Linux wheel is the
# CUDA one, a CPU index or wheel house gives +cpu (benchmarks/device_check.sh says which).
.venv/bin/python -m pip install -q -e ".${extras}"
echo "setup: ready (.venv)" >&2
