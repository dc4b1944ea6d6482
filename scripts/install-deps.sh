#!/usr/bin/env bash
# Installs every Debian 12 package this project needs to build, test, benchmark
# and plot, and points BLAS at the OpenMP OpenBLAS. Idempotent: when everything
# is present it changes nothing. Needs root (or sudo) only when it installs.
#
#   scripts/install-deps.sh [--test-tools]
#
# --test-tools adds what only the tests use: docker-compose and kubectl, which
# validate deploy/ without a container engine or a cluster, and Chromium, which
# loads the dashboard headless.
set -euo pipefail

PACKAGES=(
  build-essential cmake git pkg-config
  libtorch-dev libopenblas0-openmp libopenblas-openmp-dev
  libgrpc++-dev protobuf-compiler-grpc libprotobuf-dev protobuf-compiler libabsl-dev zlib1g-dev
  libeigen3-dev libspdlog-dev libfmt-dev libcli11-dev nlohmann-json3-dev
  libgtest-dev libbenchmark-dev
  prometheus-cpp-dev libcpp-httplib-dev
  gnuplot-nox jq openssl
  python3-dev pybind11-dev python3-numpy  # the Python package (python/)
  clang clang-format  # the thread-safety analysis and the format check (scripts/check-*.sh)
)

if [ "${1:-}" = --test-tools ]; then
  PACKAGES+=(docker-compose chromium)
  # Any kubectl will do (kustomize is built in); Debian's is kubernetes-client.
  command -v kubectl >/dev/null 2>&1 || PACKAGES+=(kubernetes-client)
elif [ $# -gt 0 ]; then
  echo "install-deps: unknown argument '$1' (only --test-tools)" >&2
  exit 2
fi

as_root() {
  if [ "$(id -u)" -eq 0 ]; then
    "$@"
  elif command -v sudo >/dev/null 2>&1; then
    sudo "$@"
  else
    echo "install-deps: need root or sudo to run: $*" >&2
    exit 1
  fi
}

missing=()
for p in "${PACKAGES[@]}"; do
  dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed" || missing+=("$p")
done
if [ ${#missing[@]} -gt 0 ]; then
  echo "install-deps: installing ${missing[*]}"
  as_root apt-get update -qq
  as_root env DEBIAN_FRONTEND=noninteractive apt-get install -y -qq --no-install-recommends \
    "${missing[@]}"
fi

# LibTorch links libblas.so.3 / liblapack.so.3. The reference BLAS is ~4x slower
# and the pthread OpenBLAS ignores torch's thread count, so pin the OpenMP one.
arch=$(dpkg-architecture -qDEB_HOST_MULTIARCH 2>/dev/null || gcc -print-multiarch)
for lib in libblas.so.3 liblapack.so.3; do
  want="/usr/lib/$arch/openblas-openmp/$lib"
  have=$(update-alternatives --query "$lib-$arch" 2>/dev/null | sed -n 's/^Value: //p')
  if [ -e "$want" ] && [ "$have" != "$want" ]; then
    echo "install-deps: pointing $lib at $want"
    as_root update-alternatives --set "$lib-$arch" "$want"
  fi
done

echo "install-deps: all ${#PACKAGES[@]} packages present"
