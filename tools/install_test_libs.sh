#!/bin/sh
# System libraries the tests use as independent references (never needed to run hemilux):
#   lib3ds-1-3  lib3ds 1.3, the library the seed paper's program read .3ds files with;
#               tests/test_3ds.py drives it through ctypes to write and read .3ds files.
# Installed with apt-get (Debian); run as root or with password-less sudo. Where it cannot be
# installed this script says so and exits 0: the tests that need the library are then skipped,
# each with the reason.
set -u
if ldconfig -p 2>/dev/null | grep -q 'lib3ds-1\.so\.3'; then
    exit 0
fi
if ! command -v apt-get >/dev/null 2>&1; then
    echo "install_test_libs: no apt-get here; lib3ds-1-3 not installed, tests/test_3ds.py's lib3ds tests will be skipped" >&2
    exit 0
fi
SUDO=""
if [ "$(id -u)" -ne 0 ]; then
    SUDO="sudo -n"
fi
export DEBIAN_FRONTEND=noninteractive
if $SUDO apt-get update -qq >/dev/null && $SUDO apt-get install -y -qq lib3ds-1-3 >/dev/null; then
    echo "install_test_libs: installed lib3ds-1-3" >&2
else
    echo "install_test_libs: could not install lib3ds-1-3; tests/test_3ds.py's lib3ds tests will be skipped" >&2
fi
exit 0
