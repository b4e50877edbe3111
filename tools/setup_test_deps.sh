#!/usr/bin/env bash
# What the test suite needs beyond pip and cargo, set up by `make test` itself:
# clippy and rustfmt (lint), and a headless Chromium (the report test renders the HTML report
# in a real browser). Installs what is missing where the package manager allows it; where it
# does not, fails with one line saying how to get it.
set -euo pipefail

if command -v rustup >/dev/null; then
  rustup component add clippy rustfmt >/dev/null 2>&1 || true
fi
for tool in cargo-clippy rustfmt; do
  command -v "$tool" >/dev/null || { echo "make test: $tool is missing: rustup component add clippy rustfmt" >&2; exit 2; }
done

for browser in chromium chromium-browser google-chrome; do
  command -v "$browser" >/dev/null && exit 0
done
sudo=""
[ "$(id -u)" = 0 ] || { sudo -n true 2>/dev/null && sudo="sudo -n"; } || true
if command -v apt-get >/dev/null && { [ "$(id -u)" = 0 ] || [ -n "$sudo" ]; }; then
  echo "make test: installing chromium with apt-get (the report test renders in it)" >&2
  export DEBIAN_FRONTEND=noninteractive
  $sudo apt-get update -qq
  $sudo apt-get install -y -qq --no-install-recommends chromium >/dev/null
  exit 0
fi
echo "make test: chromium is missing and cannot be installed here: install it (Debian/Ubuntu: apt-get install chromium) and rerun" >&2
exit 2
