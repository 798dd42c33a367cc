#!/usr/bin/env bash
# SPDX-License-Identifier: Apache-2.0
# Builds oneTBB instrumented for ThreadSanitizer into .deps/tbb-tsan (for the 'tsan' preset).
# Debian's libtbb.so.12 is not instrumented, so TSan cannot see the synchronisation inside TBB's
# scheduler and reports every parallel_for body as a race. We rebuild the very version Debian
# ships (its source package, with Debian's patches) with clang -fsanitize=thread; the tsan build
# links against it and runs with it first on the library path. About 30 s on 2 cores. Idempotent.
set -euo pipefail
here="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
deps="$here/.deps"
prefix="$deps/tbb-tsan"
version="$(dpkg-query -W -f='${source:Version}' libtbb-dev 2>/dev/null || true)"
[ -n "$version" ] || { echo "tsan-deps: libtbb-dev is not installed (run scripts/deps.sh)" >&2; exit 1; }
if [ -f "$prefix/.stamp" ] && [ "$(cat "$prefix/.stamp")" = "$version" ]; then
    exit 0
fi
command -v dpkg-source >/dev/null || apt-get install -y --no-install-recommends dpkg-dev >/dev/null
work="$deps/src"
rm -rf "$work" "$prefix"
mkdir -p "$work/lists/partial"
# Debian's source packages from the same mirror as the binary ones, through a private apt state
# (the machine's own sources.list is left alone).
mirror="$(sed -n 's/^URIs: *\(http[^ ]*debian\)$/\1/p' /etc/apt/sources.list.d/debian.sources 2>/dev/null | head -n1)"
mirror="${mirror:-http://deb.debian.org/debian}"
codename="$(. /etc/os-release && echo "$VERSION_CODENAME")"
printf 'deb-src %s %s main\ndeb-src %s %s-updates main\ndeb-src %s-security %s-security main\n' \
    "$mirror" "$codename" "$mirror" "$codename" "$mirror" "$codename" > "$work/sources.list"
apt_opts=(-o "Dir::Etc::SourceList=$work/sources.list" -o Dir::Etc::SourceParts=/dev/null
          -o "Dir::State::Lists=$work/lists" -o APT::Sandbox::User=root)
apt-get "${apt_opts[@]}" update -qq
(cd "$work" && apt-get "${apt_opts[@]}" source -qq "onetbb=$version" >/dev/null)
src="$(find "$work" -maxdepth 1 -type d -name 'onetbb-*' | head -n1)"
[ -d "$src" ] || { echo "tsan-deps: Debian's onetbb source $version was not unpacked" >&2; exit 1; }
cmake -S "$src" -B "$work/build" -DCMAKE_BUILD_TYPE=RelWithDebInfo \
    -DCMAKE_C_COMPILER=clang -DCMAKE_CXX_COMPILER=clang++ -DCMAKE_CXX_FLAGS_RELWITHDEBINFO="-O1 -g" \
    -DTBB_SANITIZE=thread -DTBB_TEST=OFF -DTBB_EXAMPLES=OFF -DTBB_STRICT=OFF -DTBBMALLOC_BUILD=OFF \
    -DCMAKE_INSTALL_PREFIX="$prefix" >/dev/null
cmake --build "$work/build" -j "$(nproc)" --target tbb >/dev/null
cmake --install "$work/build" >/dev/null
echo "$version" > "$prefix/.stamp"
rm -rf "$work"
echo "tsan-deps: oneTBB $version with -fsanitize=thread in $prefix"
