#!/usr/bin/env bash
# Installs Mitsuba 3 for `avis bench --against-mitsuba` and the Mitsuba tests:
#   - a Python venv with mitsuba==3.9.1 and numpy   ($AVIS_MITSUBA_DIR/venv)
#   - Debian's libLLVM 19, unpacked, not installed   ($AVIS_MITSUBA_DIR/llvm19)
#     for the fast llvm_ad_rgb variant: Dr.Jit 1.5 rejects Debian 12's
#     LLVM 14 ("too old") and aborts on 15/16; scalar_rgb needs no LLVM.
# AVIS_MITSUBA_DIR defaults to ${XDG_CACHE_HOME:-~/.cache}/avis-mitsuba, where
# avis looks for it (pipeline/src/mitsuba/runner.rs). Running it again does
# nothing when both are there. Needs python3 with venv (Debian: python3-venv)
# and apt-get (to download the libLLVM package; no root needed to unpack it).
set -euo pipefail

DIR=${AVIS_MITSUBA_DIR:-${XDG_CACHE_HOME:-$HOME/.cache}/avis-mitsuba}
VENV=$DIR/venv
LLVM=$DIR/llvm19
LIB=$LLVM/usr/lib/x86_64-linux-gnu/libLLVM.so.19.1
PY=${PYTHON:-python3}
VERSION=3.9.1

if "$VENV/bin/python" -c "import sys, numpy, mitsuba; sys.exit(mitsuba.__version__ != '$VERSION')" 2>/dev/null; then
    echo "install-mitsuba: $VENV has mitsuba $VERSION"
else
    echo "install-mitsuba: creating $VENV"
    "$PY" -m venv "$VENV"
    "$VENV/bin/python" -m pip install --quiet --disable-pip-version-check "mitsuba==$VERSION" numpy
fi

if [ -f "$LIB" ]; then
    echo "install-mitsuba: $LIB is there"
else
    tmp=$(mktemp -d)
    trap 'rm -rf "$tmp"' EXIT
    # apt-get download writes into the working directory; as root it warns
    # that the _apt user cannot read it, which is harmless.
    if ! (cd "$tmp" && apt-get download libllvm19 2>/dev/null); then
        apt-get update -qq
        (cd "$tmp" && apt-get download libllvm19)
    fi
    mkdir -p "$LLVM"
    dpkg -x "$tmp"/libllvm19_*.deb "$LLVM"
    echo "install-mitsuba: unpacked libLLVM 19 into $LLVM"
fi

missing=$(ldd "$LIB" | awk '/not found/ {print $1}' | tr '\n' ' ')
if [ -n "$missing" ]; then
    echo "install-mitsuba: libLLVM 19 needs $missing: apt-get install the packages that provide them" >&2
    exit 1
fi
DRJIT_LIBLLVM_PATH=$LIB "$VENV/bin/python" -c \
    "import mitsuba as mi; mi.set_variant('llvm_ad_rgb'); mi.set_variant('scalar_rgb'); print('install-mitsuba: mitsuba', mi.__version__, 'runs llvm_ad_rgb and scalar_rgb')"
