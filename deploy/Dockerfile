# The desac binary on Debian 12, in two stages: the build stage installs the
# toolchain with the same script as on a bare machine and builds; the runtime
# stage holds only the binary and the shared libraries it loads. Build from
# the repository root (scripts/build-image.sh also works without a daemon):
#   docker build -f deploy/Dockerfile -t desac .
FROM debian:12 AS build
RUN apt-get update && apt-get install -y --no-install-recommends ca-certificates && rm -rf /var/lib/apt/lists/*
WORKDIR /src
# The install script alone first, so that editing a source reuses this layer.
COPY scripts/install-deps.sh scripts/
RUN scripts/install-deps.sh && rm -rf /var/lib/apt/lists/*
COPY . .
# Every library the binary loads but the C library's, copied under its soname
# (libblas.so.3 is the OpenMP OpenBLAS install-deps.sh selects).
RUN scripts/build.sh -DDESAC_BUILD_TESTS=OFF -DDESAC_BUILD_BENCHMARKS=OFF \
 && mkdir -p /opt/desac/bin /opt/desac/lib \
 && cp build/bin/desac build/bin/desac-actor build/bin/desac-replay build/bin/desac-status /opt/desac/bin/ \
 && ldd build/bin/desac | awk '$2 == "=>" && $3 ~ /^\// {print $1, $3}' \
    | grep -v -E '^(libc|libm|libpthread|libdl|librt|libresolv)\.so' \
    | while read -r name path; do cp -L "$path" "/opt/desac/lib/$name"; done

FROM debian:12
COPY --from=build /opt/desac /opt/desac
ENV LD_LIBRARY_PATH=/opt/desac/lib PATH=/opt/desac/bin:$PATH
# Fails the build if a library is missing.
RUN desac --version && desac-actor --version && desac-replay --version && desac-status --version
# The servers run as an unprivileged user (uid 10001): a volume for /runs or
# /replay must be writable by it (k8s: the pods' fsGroup 10001).
RUN useradd --system --uid 10001 --user-group --no-create-home --shell /usr/sbin/nologin desac
USER 10001:10001
# Replay 50051, learner 50052 (gRPC; both serve grpc.health.v1 and
# reflection); 9100 is where compose and k8s serve /metrics.
EXPOSE 50051 50052 9100
ENTRYPOINT ["/opt/desac/bin/desac"]
CMD ["--help"]
