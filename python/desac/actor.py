"""python3 -m desac.actor: `desac actor` for an environment written in Python.

    python3 -m desac.actor --make mypackage.envs:make_env --envs 16 \
        --replay 127.0.0.1:50051 --learner 127.0.0.1:50052

--make names a function that takes num_envs and seed and returns the
environment (Gymnasium's vector API, or one plain environment when --envs is
1); the other flags are `desac actor`'s. Exit 0 when the learner is done, 1
with one line on stderr when the actor ends otherwise, 2 for bad flags.
"""

import argparse
import importlib
import sys

import desac


def _parser():
    p = argparse.ArgumentParser(prog="python3 -m desac.actor", description=__doc__.split("\n\n")[0])
    p.add_argument("--make", required=True, metavar="MODULE:FUNCTION",
                   help="function(num_envs, seed) that returns the environment")
    p.add_argument("--replay", default="127.0.0.1:50051", help="host:port of the replay server")
    p.add_argument("--learner", default="127.0.0.1:50052", help="host:port of the learner")
    p.add_argument("--id", type=int, default=0, help="this actor's id (names its env and policy streams)")
    p.add_argument("--envs", type=int, default=16, help="environments stepped together, K")
    p.add_argument("--chunk", type=int, default=256, help="transitions per Insert message")
    p.add_argument("--seed", type=int, default=1, help="the run's seed (the learner's)")
    p.add_argument("--log-every-ms", type=int, default=10000, help="progress line interval")
    p.add_argument("--token-file", help="file holding the bearer token (else DESAC_TOKEN)")
    p.add_argument("--tls-ca", help="CA certificate that signed the servers'")
    p.add_argument("--tls-cert", help="this client's certificate (mTLS)")
    p.add_argument("--tls-key", help="this client's key (mTLS)")
    return p


def _factory(spec):
    module, _, name = spec.partition(":")
    if not module or not name:
        raise ValueError(f"--make must be MODULE:FUNCTION, got '{spec}'")
    return getattr(importlib.import_module(module), name)


def main(argv=None):
    args = _parser().parse_args(argv)
    try:
        env = _factory(args.make)(num_envs=args.envs, seed=args.seed)
        actor = desac.Actor(env, replay=args.replay, learner=args.learner, id=args.id, seed=args.seed,
                            chunk=args.chunk, log_every_ms=args.log_every_ms, token_file=args.token_file,
                            tls_ca=args.tls_ca, tls_cert=args.tls_cert, tls_key=args.tls_key)
        actor.run()
    except KeyboardInterrupt:
        return 0
    except Exception as e:  # one line, as `desac actor` prints it
        print(f"desac actor {args.id}: error: {e}", file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
