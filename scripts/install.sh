#!/usr/bin/env bash
# Installs trex under PREFIX from an existing cargo build, so that `trex-host demo` works from
# any directory:
#   PREFIX/bin/trex-host                  the host
#   PREFIX/lib/trex/libtrex_*.so          the plugins registry.d names
#   PREFIX/share/trex/registry.d/         the registry files and the models they name
# The host finds the registry beside itself (PREFIX/share/trex/registry.d) and the plugins in
# PREFIX/lib/trex (ARCHITECTURE.md, "Installation").
#
# usage: scripts/install.sh [--profile release|debug] PREFIX
#   (build first: cargo build --release --workspace; $CARGO_TARGET_DIR is honoured)
set -euo pipefail

profile=release
case "${1:-}" in
  --profile) profile=${2:?--profile needs release or debug}; shift 2 ;;
esac
prefix=${1:?usage: scripts/install.sh [--profile release|debug] PREFIX}
root=$(cd "$(dirname "$0")/.." && pwd)
built=${CARGO_TARGET_DIR:-$root/target}/$profile

build="cargo build --workspace"
[[ $profile == release ]] && build+=" --release"
if [[ ! -x $built/trex-host ]]; then
  echo "install.sh: $built/trex-host is missing: run \`$build\` first" >&2
  exit 2
fi

install -d "$prefix/bin" "$prefix/lib/trex" "$prefix/share/trex"
install -m 755 "$built/trex-host" "$prefix/bin/trex-host"
for toml in "$root"/registry.d/*.toml; do
  library=$(sed -n 's/^library *= *"\(.*\)"/\1/p' "$toml")
  if [[ ! -f $built/$library ]]; then
    echo "install.sh: $built/$library (named by $toml) is missing: run \`$build\` first" >&2
    exit 2
  fi
  install -m 755 "$built/$library" "$prefix/lib/trex/$library"
done
rm -rf "$prefix/share/trex/registry.d"
cp -R "$root/registry.d" "$prefix/share/trex/registry.d"
echo "installed trex-host, $(ls "$prefix/lib/trex" | wc -l) plugins and the registry under $prefix"
