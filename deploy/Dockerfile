# The desac binary on Debian 12, built with the same install script as on a
# bare machine. Build from the repository root:
#   docker build -f deploy/Dockerfile -t desac .
FROM debian:12
RUN apt-get update && apt-get install -y --no-install-recommends ca-certificates && rm -rf /var/lib/apt/lists/*
WORKDIR /src
COPY . /src
RUN scripts/install-deps.sh && rm -rf /var/lib/apt/lists/* \
 && scripts/build.sh -DDESAC_BUILD_TESTS=OFF -DDESAC_BUILD_BENCHMARKS=OFF \
 && cp build/bin/desac /usr/local/bin/desac && rm -rf build
# The servers run as an unprivileged user (uid 10001): a volume for /runs or
# /replay must be writable by it (k8s: the pods' fsGroup 10001).
RUN useradd --system --uid 10001 --user-group --no-create-home --shell /usr/sbin/nologin desac
USER 10001:10001
# Replay 50051, learner 50052 (gRPC; both serve grpc.health.v1 and reflection).
EXPOSE 50051 50052
ENTRYPOINT ["/usr/local/bin/desac"]
CMD ["--help"]
