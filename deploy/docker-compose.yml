# The distributed service in containers on one host:
#   docker build -f deploy/Dockerfile -t desac .
#   (umask 077; od -An -N32 -tx1 /dev/urandom | tr -d ' \n' > deploy/token)   # the shared token, once
#   deploy/make-tls.sh deploy/tls                                              # a throwaway CA, once
#   mkdir -p deploy/runs
#   DESAC_UID=$(id -u) DESAC_GID=$(id -g) docker compose -f deploy/docker-compose.yml up --scale actor=4
#   build/bin/desac status --learner 127.0.0.1:50052 --token-file deploy/token \
#     --tls-ca deploy/tls/ca.pem --tls-cert deploy/tls/cert.pem --tls-key deploy/tls/key.pem
# Inside the containers the servers listen on all interfaces (the compose
# network); only the learner's status port is published, on the host's loopback.
# Every call carries the token of deploy/token and goes over TLS, both ends
# showing the certificate of deploy/tls (mTLS); all four files are compose
# secrets, read by the containers as you (DESAC_UID), since only you may read them.
services:
  replay:
    image: desac
    # Checkpointed beside the learner's run, so a restarted replay (or a
    # restarted stack) goes on with its contents.
    command: ["replay", "--listen", "0.0.0.0:50051", "--preset", "fast",
              "--checkpoint-dir", "/runs/replay", "--checkpoint-every-s", "30",
              "--token-file", "/run/secrets/desac_token", "--tls-ca", "/run/secrets/desac_tls_ca", "--tls-cert", "/run/secrets/desac_tls_cert",
              "--tls-key", "/run/secrets/desac_tls_key", "--mtls"]
    secrets: [desac_token, desac_tls_ca, desac_tls_cert, desac_tls_key]
    user: "${DESAC_UID:-10001}:${DESAC_GID:-10001}"  # who owns what it writes to ./runs
    volumes:
      - ./runs:/runs
    stop_signal: SIGTERM
  learner:
    image: desac
    command: ["learner", "--listen", "0.0.0.0:50052", "--replay", "replay:50051", "--preset", "fast",
              "--algo", "desac", "--out", "/runs/learner", "--resume-if-exists",
              "--token-file", "/run/secrets/desac_token", "--tls-ca", "/run/secrets/desac_tls_ca", "--tls-cert", "/run/secrets/desac_tls_cert",
              "--tls-key", "/run/secrets/desac_tls_key", "--mtls"]
    secrets: [desac_token, desac_tls_ca, desac_tls_cert, desac_tls_key]
    depends_on: [replay]
    user: "${DESAC_UID:-10001}:${DESAC_GID:-10001}"  # who owns what it writes to ./runs
    volumes:
      - ./runs:/runs
    ports:
      - "127.0.0.1:50052:50052"
    stop_signal: SIGTERM
  actor:
    image: desac
    command: ["actor", "--replay", "replay:50051", "--learner", "learner:50052", "--id-from-hostname",
              "--envs", "16", "--token-file", "/run/secrets/desac_token", "--tls-ca", "/run/secrets/desac_tls_ca", "--tls-cert", "/run/secrets/desac_tls_cert",
              "--tls-key", "/run/secrets/desac_tls_key"]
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
