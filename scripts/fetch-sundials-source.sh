#!/usr/bin/env bash
# Debian's source package of the installed libsundials-dev, into third_party/sundials/<version>/,
# where CMake finds it: the upstream tarball (sundials_<upstream>.orig.tar.xz), from which CMake
# builds CVODES and ARKODE with optimisation (cmake/sundials_optimised.cmake), and SUNDIALS' own
# dense LU (src/sundials/sundials_dense.c, for src/sundials_dense_opt.c). Debian builds the library
# without optimisation (its rules pass -DCMAKE_C_FLAGS=-fcommon and no build type, so dpkg's
# -O2 never reaches the compiler); compiled with optimisation and without contraction, the same
# source performs the same IEEE operations in the same order: the same bits
# (docs/performance.md, "Sixth session" and "Eleventh session").
#
# Best effort: without the source (no network, another version) the build uses the library's
# own routines, the same bits, slower. Downloads through apt with a private source list and
# state directory (the system's apt configuration is not touched), so apt checks the files
# against Debian's signed Sources index.
set -uo pipefail
root="$(cd "$(dirname "$0")/.." && pwd)"
version="$(dpkg-query -W -f='${Version}' libsundials-dev 2>/dev/null)" || exit 0
dest="$root/third_party/sundials/$version"
[[ -f "$dest/sundials_dense.c" ]] && compgen -G "$dest/sundials_*.orig.tar.[xg]z" > /dev/null &&
  exit 0

work="$(mktemp -d)"
trap 'rm -rf "$work"' EXIT
codename="$(. /etc/os-release && echo "${VERSION_CODENAME:-}")"
[[ -n $codename ]] || exit 0
mkdir -p "$work/lists/partial" "$work/get"
printf 'deb-src [signed-by=/usr/share/keyrings/debian-archive-keyring.gpg] http://deb.debian.org/debian %s main\n' \
  "$codename" > "$work/sources.list"
apt_opts=(-q -o "Dir::Etc::SourceList=$work/sources.list" -o Dir::Etc::SourceParts=/dev/null
          -o "Dir::State::Lists=$work/lists" -o Debug::NoLocking=1 -o APT::Sandbox::User=root)
if ! (apt-get "${apt_opts[@]}" update > "$work/log" 2>&1 &&
      cd "$work/get" && apt-get "${apt_opts[@]}" source --download-only "sundials=$version" \
        >> "$work/log" 2>&1); then
  echo "fetch-sundials-source: could not fetch Debian's sundials $version source; the build" \
       "uses Debian's unoptimised libraries (the same results, slower)" >&2
  exit 0
fi
orig=("$work"/get/sundials_*.orig.tar.*)
if ! tar -xf "${orig[0]}" -C "$work" --wildcards '*/src/sundials/sundials_dense.c' 2>> "$work/log"; then
  echo "fetch-sundials-source: sundials_dense.c not found in ${orig[0]##*/}" >&2
  exit 0
fi
mkdir -p "$dest"
cp "$work"/sundials-*/src/sundials/sundials_dense.c "$dest/"
# The whole source package: the upstream tarball CMake builds, and Debian's .dsc and patches
# (debian/patches; cmake/sundials_optimised.cmake says why they are not applied), each copied
# under a temporary name and renamed, so that an interrupted copy leaves no file CMake reads.
for f in "$work"/get/sundials_*; do
  name="${f##*/}"
  if ! { cp "$f" "$dest/$name.tmp" && mv "$dest/$name.tmp" "$dest/$name"; }; then
    rm -f "$dest/$name.tmp"
    echo "fetch-sundials-source: could not copy $name into ${dest#"$root"/}" >&2
    exit 0
  fi
done
echo "fetch-sundials-source: SUNDIALS' source ($version) in ${dest#"$root"/}" >&2
