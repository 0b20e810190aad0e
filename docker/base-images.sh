#!/usr/bin/env bash
# Makes the Dockerfile's base images, docker.io/library/debian:bookworm{,-slim}, with mmdebstrap when
# they are not in podman's store (here no image registry is reachable, only Debian's package mirror).
# Both are one minbase bookworm: the build stage installs what it needs with apt-get anyway.
# Usage: bash docker/base-images.sh [--force]
set -euo pipefail

images=(docker.io/library/debian:bookworm-slim docker.io/library/debian:bookworm)
force=${1:-}
missing=()
for image in "${images[@]}"; do
  if [ "$force" = --force ] || ! podman image exists "$image"; then missing+=("$image"); fi
done
[ ${#missing[@]} -eq 0 ] && exit 0

# Use this machine's Debian mirror (and its apt settings) when it runs bookworm, so apt-get inside the
# build reaches the same place as apt-get here; otherwise mmdebstrap's default, deb.debian.org.
mirror=()
if grep -qx 'VERSION_CODENAME=bookworm' /etc/os-release 2>/dev/null; then
  if [ -f /etc/apt/sources.list.d/debian.sources ]; then
    mirror=(/etc/apt/sources.list.d/debian.sources)
  elif [ -s /etc/apt/sources.list ]; then
    mirror=(/etc/apt/sources.list)
  fi
fi
aptopts=()
# A snapshot mirror serves Release files past their Valid-Until date; keep apt as lenient as here.
if apt-config dump 2>/dev/null | grep -q '^Acquire::Check-Valid-Until "false";'; then
  aptopts+=(--aptopt='Acquire::Check-Valid-Until "false"')
fi

tmp=$(mktemp -d)
trap 'rm -rf "$tmp"' EXIT
# merged-usr hook: the /usr symlinks without the usrmerge package, which would pull in perl (~50 MB).
# The dpkg excludes are the ones Debian's slim images use; they stay in the image for later installs.
mmdebstrap --variant=minbase --quiet \
  --hook-dir=/usr/share/mmdebstrap/hooks/merged-usr \
  "${aptopts[@]}" \
  --dpkgopt='path-exclude=/usr/share/man/*' \
  --dpkgopt='path-exclude=/usr/share/doc/*' \
  --dpkgopt='path-include=/usr/share/doc/*/copyright' \
  --dpkgopt='path-exclude=/usr/share/locale/*' \
  --dpkgopt='path-exclude=/usr/share/info/*' \
  bookworm "$tmp/rootfs.tar" "${mirror[@]}"
for image in "${missing[@]}"; do
  podman import --change 'CMD ["bash"]' "$tmp/rootfs.tar" "$image" >/dev/null
  echo "base image: $image"
done
