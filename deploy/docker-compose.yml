# The distributed service in containers on one host:
#   docker build -f deploy/Dockerfile -t desac .
#   docker compose -f deploy/docker-compose.yml up --scale actor=4
#   docker compose -f deploy/docker-compose.yml exec learner desac status --learner 127.0.0.1:50052
# Inside the containers the servers listen on all interfaces (the compose
# network); only the learner's status port is published, on the host's loopback.
services:
  replay:
    image: desac
    # Checkpointed beside the learner's run, so a restarted replay (or a
    # restarted stack) goes on with its contents.
    command: ["replay", "--listen", "0.0.0.0:50051", "--preset", "fast",
              "--checkpoint-dir", "/runs/replay", "--checkpoint-every-s", "30"]
    volumes:
      - ./runs:/runs
    stop_signal: SIGTERM
  learner:
    image: desac
    command: ["learner", "--listen", "0.0.0.0:50052", "--replay", "replay:50051", "--preset", "fast",
              "--algo", "desac", "--out", "/runs/learner", "--resume-if-exists"]
    depends_on: [replay]
    volumes:
      - ./runs:/runs
    ports:
      - "127.0.0.1:50052:50052"
    stop_signal: SIGTERM
  actor:
    image: desac
    command: ["actor", "--replay", "replay:50051", "--learner", "learner:50052", "--id-from-hostname",
              "--envs", "16"]
    depends_on: [replay, learner]
    stop_signal: SIGTERM
