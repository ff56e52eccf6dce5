#!/usr/bin/env bash
# Build flexspine's distributions into dist/ (or the folder given as $1):
#
#   flexspine-VERSION.tar.gz                                 the sdist: builds wherever cargo is
#   flexspine-VERSION-cp39-abi3-manylinux2014_x86_64.manylinux_2_17_x86_64.whl
#                                                            one binary wheel for every CPython >= 3.9
#                                                            (on Linux x86_64; elsewhere the native tag)
#
# As a build frontend does, the wheel is built from the unpacked sdist, so a file the
# sdist lacks fails here. On Linux the extension is linked by zig (the PyPI package
# `ziglang`) against the symbols of glibc 2.17, which makes the wheel manylinux2014
# without a Docker image; `auditwheel show` reports the tag. maturin, ziglang and
# auditwheel are in the `test` extra: `python3 -m pip install ".[test]"` installs them.
#
# Compiled dependencies are kept in the repository's target/ (target/<triple>/release),
# so a second build only recompiles flexspine's own two crates. The artefacts are built
# in a temporary folder and moved into the output folder at the end: a failed build
# leaves the previous ones in place.
set -euo pipefail

ROOT="$(cd "$(dirname "$0")/.." && pwd)"
OUT="$(mkdir -p "${1:-$ROOT/dist}" && cd "${1:-$ROOT/dist}" && pwd)"
PYTHON="${PYTHON:-python3}"
export CARGO_TARGET_DIR="${CARGO_TARGET_DIR:-$ROOT/target}"

maturin() { "$PYTHON" -m maturin "$@"; }

TMP="$(mktemp -d "$OUT/.build.XXXXXX")"   # same file system: the final moves are renames
trap 'rm -rf "$TMP"' EXIT

echo "== sdist"
(cd "$ROOT" && maturin sdist --out "$TMP/out")
SDIST="$(ls "$TMP"/out/flexspine-*.tar.gz)"

echo "== wheel, built from the unpacked $(basename "$SDIST")"
# a fixed place under target/ (keeps cargo's fingerprints of the dependencies); the files
# get the current time (--touch), so flexspine's crates are always rebuilt from this sdist
SRC="$CARGO_TARGET_DIR/sdist-build"
rm -rf "$SRC" && mkdir -p "$SRC"
tar -xzf "$SDIST" -C "$SRC" --touch
UNPACKED="$(ls -d "$SRC"/flexspine-*/)"

WHEEL_ARGS=(--release --out "$TMP/out")
if [ "$(uname -s)" = "Linux" ]; then
    # cargo-zigbuild (inside maturin) finds zig as `python3 -m ziglang` or `zig` on PATH;
    # put a `zig` of this interpreter's ziglang on PATH so that either works
    "$PYTHON" -c "import ziglang" 2>/dev/null || {
        echo "build_dist.sh: the PyPI package ziglang is missing for $PYTHON (pip install ziglang)" >&2; exit 1; }
    mkdir -p "$TMP/bin"
    printf '#!/bin/sh\nexec "%s" -m ziglang "$@"\n' "$(command -v "$PYTHON")" > "$TMP/bin/zig"
    chmod +x "$TMP/bin/zig"
    export PATH="$TMP/bin:$PATH"
    WHEEL_ARGS+=(--zig --compatibility manylinux2014)
fi
(cd "$UNPACKED" && maturin build "${WHEEL_ARGS[@]}")
rm -rf "$SRC"

WHEEL="$(ls "$TMP"/out/flexspine-*.whl)"
if [ "$(uname -s)" = "Linux" ] && "$PYTHON" -c "import auditwheel" 2>/dev/null; then
    echo "== auditwheel show $(basename "$WHEEL")"
    "$PYTHON" -m auditwheel show "$WHEEL"
fi

for f in "$TMP"/out/*; do
    mv -f "$f" "$OUT/"
    echo "built $OUT/$(basename "$f")"
done
