# The distributed service in containers on one host:
#   scripts/build-image.sh                                                     # the image desac
#   (umask 077; od -An -N32 -tx1 /dev/urandom | tr -d ' \n' > deploy/token)   # the shared token, once
#   deploy/make-tls.sh deploy/tls                                              # a throwaway CA, once
#   mkdir -p runs/compose
#   DESAC_UID=$(id -u) DESAC_GID=$(id -g) docker compose -f deploy/docker-compose.yml up --scale actor=4
#   build/bin/desac status --learner 127.0.0.1:50052 --token-file deploy/token \
#     --tls-ca deploy/tls/ca.pem --tls-cert deploy/tls/cert.pem --tls-key deploy/tls/key.pem
#   curl -s 127.0.0.1:9102/metrics    # the learner's metrics (the replay's on 9101)
# Inside the containers the servers listen on all interfaces (the compose
# network); only the learner's status port and the servers' metrics are
# published, on the host's loopback. Runs and the replay's checkpoint go to
# the repository's runs/compose (ignored by git).
# Every call carries the token of deploy/token and goes over TLS, both ends
# showing the certificate of deploy/tls (mTLS); all four files are compose
# secrets, read by the containers as you (DESAC_UID), since only you may read them.
services:
  replay:
    image: desac
    build: {context: .., dockerfile: deploy/Dockerfile}  # `up --build` builds it with docker
    # Checkpointed beside the learner's run, so a restarted replay (or a
    # restarted stack) goes on with its contents.
    entrypoint: ["/opt/desac/bin/desac-replay"]  # `desac replay` without LibTorch: 28 MB instead of 178 MB
    command: ["--listen", "0.0.0.0:50051", "--preset", "fast",
              "--checkpoint-dir", "/runs/replay", "--checkpoint-every-s", "30",
              "--token-file", "/run/secrets/desac_token", "--tls-ca", "/run/secrets/desac_tls_ca", "--tls-cert", "/run/secrets/desac_tls_cert",
              "--tls-key", "/run/secrets/desac_tls_key", "--mtls", "--metrics-listen", "0.0.0.0:9100"]
    secrets: [desac_token, desac_tls_ca, desac_tls_cert, desac_tls_key]
    user: "${DESAC_UID:-10001}:${DESAC_GID:-10001}"  # who owns what it writes to runs/compose
    volumes:
      - ../runs/compose:/runs
    ports:
      - "127.0.0.1:9101:9100"
    stop_signal: SIGTERM
  learner:
    image: desac
    command: ["learner", "--listen", "0.0.0.0:50052", "--replay", "replay:50051", "--preset", "fast",
              "--algo", "desac", "--out", "/runs/learner", "--resume-if-exists",
              "--token-file", "/run/secrets/desac_token", "--tls-ca", "/run/secrets/desac_tls_ca", "--tls-cert", "/run/secrets/desac_tls_cert",
              "--tls-key", "/run/secrets/desac_tls_key", "--mtls", "--metrics-listen", "0.0.0.0:9100"]
    secrets: [desac_token, desac_tls_ca, desac_tls_cert, desac_tls_key]
    depends_on: [replay]
    user: "${DESAC_UID:-10001}:${DESAC_GID:-10001}"  # who owns what it writes to runs/compose
    volumes:
      - ../runs/compose:/runs
    ports:
      - "127.0.0.1:50052:50052"
      - "127.0.0.1:9102:9100"
    stop_signal: SIGTERM
  actor:
    image: desac
    entrypoint: ["/opt/desac/bin/desac-actor"]  # `desac actor` without LibTorch: a ninth of the memory
    command: ["--replay", "replay:50051", "--learner", "learner:50052", "--id-from-hostname",
              "--envs", "16", "--token-file", "/run/secrets/desac_token", "--tls-ca", "/run/secrets/desac_tls_ca", "--tls-cert", "/run/secrets/desac_tls_cert",
              "--tls-key", "/run/secrets/desac_tls_key", "--metrics-listen", "0.0.0.0:9100"]
    secrets: [desac_token, desac_tls_ca, desac_tls_cert, desac_tls_key]
    depends_on: [replay, learner]
    user: "${DESAC_UID:-10001}:${DESAC_GID:-10001}"  # who may read the secrets
    stop_signal: SIGTERM
secrets:
  desac_token:
    file: ./token
  desac_tls_ca:
    file: ./tls/ca.pem
  desac_tls_cert:
    file: ./tls/cert.pem
  desac_tls_key:
    file: ./tls/key.pem
