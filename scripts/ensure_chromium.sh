#!/usr/bin/env bash
# Make sure Debian's Chromium is there for the preview page's browser test (tests/test_preview.py).
# Playwright drives it through executable_path=/usr/bin/chromium: it never downloads a browser.
# Installs the `chromium` package when root and apt-get are available (retrying while another
# apt/dpkg holds the lock), otherwise warns: the browser test then skips with that reason.
set -u
have_chromium() { [ -x /usr/bin/chromium ] && /usr/bin/chromium --version >/dev/null 2>&1; }
if have_chromium; then
  echo "chromium: $(/usr/bin/chromium --version 2>/dev/null | head -n1)"
  exit 0
fi
if [ "$(id -u)" = 0 ] && command -v apt-get >/dev/null 2>&1; then
  echo "chromium: installing Debian's chromium (for the preview's browser test)"
  export DEBIAN_FRONTEND=noninteractive
  for try in 1 2 3 4 5 6; do
    if apt-get install -y -qq --no-install-recommends chromium >/dev/null 2>&1; then break; fi
    apt-get update -qq >/dev/null 2>&1 && \
      apt-get install -y -qq --no-install-recommends chromium >/dev/null 2>&1 && break
    sleep 10  # another apt/dpkg may hold the lock
  done
fi
if have_chromium; then
  echo "chromium: installed $(/usr/bin/chromium --version 2>/dev/null | head -n1)"
else
  echo "chromium: WARNING: /usr/bin/chromium not available; the preview's browser test will skip" >&2
fi
exit 0
