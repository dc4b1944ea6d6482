# The distributed service in containers on one host:
#   docker build -f deploy/Dockerfile -t desac .
#   (umask 077; od -An -N32 -tx1 /dev/urandom | tr -d ' \n' > deploy/token)   # the shared token, once
#   mkdir -p deploy/runs
#   DESAC_UID=$(id -u) DESAC_GID=$(id -g) docker compose -f deploy/docker-compose.yml up --scale actor=4
#   build/bin/desac status --learner 127.0.0.1:50052 --token-file deploy/token
# Inside the containers the servers listen on all interfaces (the compose
# network); only the learner's status port is published, on the host's loopback.
# Every call carries the token of deploy/token (a compose secret).
services:
  replay:
    image: desac
    # Checkpointed beside the learner's run, so a restarted replay (or a
    # restarted stack) goes on with its contents.
    command: ["replay", "--listen", "0.0.0.0:50051", "--preset", "fast",
              "--checkpoint-dir", "/runs/replay", "--checkpoint-every-s", "30",
              "--token-file", "/run/secrets/desac_token"]
    secrets: [desac_token]
    user: "${DESAC_UID:-10001}:${DESAC_GID:-10001}"  # who owns what it writes to ./runs
    volumes:
      - ./runs:/runs
    stop_signal: SIGTERM
  learner:
    image: desac
    command: ["learner", "--listen", "0.0.0.0:50052", "--replay", "replay:50051", "--preset", "fast",
              "--algo", "desac", "--out", "/runs/learner", "--resume-if-exists",
              "--token-file", "/run/secrets/desac_token"]
    secrets: [desac_token]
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
              "--envs", "16", "--token-file", "/run/secrets/desac_token"]
    secrets: [desac_token]
    depends_on: [replay, learner]
    stop_signal: SIGTERM
secrets:
  desac_token:
    file: ./token
