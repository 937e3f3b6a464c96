#!/usr/bin/env bash
# Installs what the tests need, where it is missing, so that the README's test command is the
# one command it claims to be on a fresh machine. Idempotent and quick once done.
#
# - cargo-nextest (the test runner);
# - Debian's chromium and chromium-driver (the map page's browser test), openssl (the
#   secure set-up's certificates) and systemd (`systemd-analyze verify` of deploy/systemd),
#   through apt-get (as root, or with sudo);
# - the Python venv .venv-ci with the eclipse-zenoh client and the mcap reader
#   (tests/python/setup-venv.sh), which the interoperability tests run;
# - the npm packages of tests/js (third-party schemas the outputs are checked against), with
#   the machine's Node.js and npm (installed from Debian if missing).
set -euo pipefail
cd "$(dirname "$0")/.."

if ! command -v cargo-nextest >/dev/null 2>&1; then
  echo "tests/setup.sh: installing cargo-nextest" >&2
  cargo install cargo-nextest --locked
fi

missing=()
[ -x /usr/bin/chromium ] || missing+=(chromium)
[ -x /usr/bin/chromedriver ] || missing+=(chromium-driver)
command -v openssl >/dev/null 2>&1 || missing+=(openssl)
command -v python3 >/dev/null 2>&1 || missing+=(python3)
command -v npm >/dev/null 2>&1 || missing+=(npm)
command -v systemd-analyze >/dev/null 2>&1 || missing+=(systemd)
python3 -c 'import venv, ensurepip' >/dev/null 2>&1 || missing+=(python3-venv)
if [ "${#missing[@]}" -gt 0 ]; then
  echo "tests/setup.sh: installing ${missing[*]} (Debian packages)" >&2
  SUDO=""
  if [ "$(id -u)" -ne 0 ]; then SUDO="sudo"; fi
  $SUDO apt-get update -qq
  DEBIAN_FRONTEND=noninteractive $SUDO apt-get install -y -qq "${missing[@]}"
fi

tests/python/setup-venv.sh

if [ ! -f tests/js/node_modules/.package-lock.json ] \
  || [ tests/js/package-lock.json -nt tests/js/node_modules/.package-lock.json ]; then
  echo "tests/setup.sh: installing tests/js (npm ci)" >&2
  npm ci --prefix tests/js --no-audit --no-fund --loglevel=error
fi
