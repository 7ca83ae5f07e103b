#!/usr/bin/env bash
# Install Debian's Chromium for tests/test_report_browser.py (headless, driven over the DevTools
# protocol; no ChromeDriver or Python package needed). Idempotent: does nothing when it is there.
set -euo pipefail

if dpkg-query -W -f='${Status}' chromium 2>/dev/null | grep -q 'install ok installed' \
    && command -v chromium >/dev/null 2>&1; then
    echo "chromium already installed: $(chromium --version 2>/dev/null || echo '?')"
    exit 0
fi

SUDO=""
if [ "$(id -u)" -ne 0 ]; then SUDO="sudo"; fi
export DEBIAN_FRONTEND=noninteractive
$SUDO apt-get update -qq
# fonts-liberation: readable text in screenshots; everything else comes as chromium's dependencies.
$SUDO apt-get install -y -qq --no-install-recommends chromium fonts-liberation >/dev/null
echo "installed: $(chromium --version 2>/dev/null)"
