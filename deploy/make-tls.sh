#!/usr/bin/env bash
# Makes throwaway TLS material for one deployment with openssl:
#
#   deploy/make-tls.sh DIR [NAME]...
#
# DIR/ca.pem: a fresh CA (its key is deleted once it has signed, so nothing
# else can ever be signed by it); DIR/cert.pem and DIR/key.pem: one
# certificate for every process (server and client use, so it also serves
# mTLS), valid for localhost, 127.0.0.1, ::1, the compose service names
# replay and learner, the k8s ones desac-replay and desac-learner, and each
# NAME. The key is readable by you only. Existing files are kept: delete DIR
# to make new ones.
set -euo pipefail
dir=${1:?usage: deploy/make-tls.sh DIR [NAME]...}
shift
if [ -s "$dir/ca.pem" ] && [ -s "$dir/cert.pem" ] && [ -s "$dir/key.pem" ]; then exit 0; fi
command -v openssl > /dev/null || { echo "make-tls.sh: openssl is not installed (apt-get install openssl)" >&2; exit 1; }
mkdir -p "$dir"
umask 077
work=$(mktemp -d)
trap 'rm -rf "$work"' EXIT
names="DNS:localhost,IP:127.0.0.1,IP:::1,DNS:replay,DNS:learner,DNS:desac-replay,DNS:desac-learner"
for name in "$@"; do names="$names,DNS:$name"; done
quiet() { "$@" 2> "$work/err" || { cat "$work/err" >&2; exit 1; }; }
quiet openssl req -x509 -newkey ec -pkeyopt ec_paramgen_curve:P-256 -nodes -days 365 \
  -subj "/CN=desac throwaway CA" -keyout "$work/ca.key" -out "$work/ca.pem" \
  -addext "basicConstraints=critical,CA:TRUE" -addext "keyUsage=critical,keyCertSign"
quiet openssl req -newkey ec -pkeyopt ec_paramgen_curve:P-256 -nodes -subj "/CN=desac" \
  -keyout "$work/key.pem" -out "$work/cert.csr"
printf 'subjectAltName=%s\nextendedKeyUsage=serverAuth,clientAuth\nbasicConstraints=CA:FALSE\n' "$names" > "$work/ext"
quiet openssl x509 -req -in "$work/cert.csr" -CA "$work/ca.pem" -CAkey "$work/ca.key" -CAcreateserial -days 365 \
  -extfile "$work/ext" -out "$work/cert.pem"
chmod 644 "$work/ca.pem" "$work/cert.pem"
mv "$work/ca.pem" "$work/cert.pem" "$work/key.pem" "$dir/"
