#!/usr/bin/env bash
# Development certificates and credentials for the secure Zenoh profile (never for production).
#
#   deploy/make-dev-certs.sh [OUT_DIR] [--san IP:10.0.0.1,DNS:router.lab] [--mtls] [--days N]
#
# Writes to OUT_DIR (default deploy/dev-certs, git-ignored):
#   ca.pem, ca.key                 a private CA (ca.key stays here: it signs, nothing loads it)
#   router.pem, router.key         the router's server certificate (SANs: --san, plus localhost/127.0.0.1)
#   <role>.pem, <role>.key         one client certificate per role, CN = role (used with --mtls)
#   users.txt                      the router's user:password dictionary, random passwords
#   router.json5, <role>.json5     deploy/zenoh/*-secure.json5 rendered for this directory
# Roles: controller platform target plant recorder operator agent.
set -euo pipefail
here="$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)"
out="$here/dev-certs"; san=""; mtls=false; days=30
while [ $# -gt 0 ]; do
  case "$1" in
    --san) san="$2"; shift 2 ;;
    --mtls) mtls=true; shift ;;
    --days) days="$2"; shift 2 ;;
    -h|--help) sed -n 2,14p "$0"; exit 0 ;;
    -*) echo "make-dev-certs: unknown option $1" >&2; exit 2 ;;
    *) out="$1"; shift ;;
  esac
done
command -v openssl >/dev/null || { echo "make-dev-certs: openssl is not installed (apt-get install openssl)" >&2; exit 1; }
roles="controller platform target plant recorder operator agent"
mkdir -p "$out"; out="$(cd "$out" && pwd)"
umask 077  # private keys and passwords readable by their owner only

openssl req -x509 -newkey rsa:2048 -nodes -days "$days" -subj "/CN=heave-hil dev CA" \
  -keyout "$out/ca.key" -out "$out/ca.pem" 2>/dev/null

# A leaf certificate signed by the CA: issue NAME CN EXTENSIONS
issue() {
  openssl req -newkey rsa:2048 -nodes -subj "/CN=$2" -keyout "$out/$1.key" -out "$out/$1.csr" 2>/dev/null
  printf '%s\n' "$3" > "$out/$1.ext"
  openssl x509 -req -in "$out/$1.csr" -CA "$out/ca.pem" -CAkey "$out/ca.key" -CAcreateserial \
    -days "$days" -extfile "$out/$1.ext" -out "$out/$1.pem" 2>/dev/null
  rm -f "$out/$1.csr" "$out/$1.ext"
}
sans="DNS:localhost,IP:127.0.0.1${san:+,$san}"
issue router router "subjectAltName=$sans
basicConstraints=CA:FALSE
keyUsage=digitalSignature,keyEncipherment
extendedKeyUsage=serverAuth"
: > "$out/users.txt"
for role in $roles; do
  issue "$role" "$role" "basicConstraints=CA:FALSE
keyUsage=digitalSignature,keyEncipherment
extendedKeyUsage=clientAuth"
  echo "$role:$(openssl rand -hex 16)" >> "$out/users.txt"
done
rm -f "$out/ca.srl"

# Render the committed configs: their /etc/heave-hil paths point here, mTLS switched as asked.
render() {
  sed -e "s#/etc/heave-hil/certs#$out#g" -e "s#/etc/heave-hil/users.txt#$out/users.txt#g" \
      -e "s#enable_mtls: false#enable_mtls: $mtls#" "$1"
}
render "$here/zenoh/router-secure.json5" > "$out/router.json5"
for role in $roles; do
  password="$(grep "^$role:" "$out/users.txt" | cut -d: -f2)"
  render "$here/zenoh/client-secure.json5" | sed -e "s#@ROLE@#$role#g" -e "s#@PASSWORD@#$password#" \
    > "$out/$role.json5"
  if [ "$mtls" = false ]; then  # server-side TLS only: no client certificate offered
    sed -i -e '/connect_certificate/d' -e '/connect_private_key/d' "$out/$role.json5"
  fi
done
echo "make-dev-certs: wrote CA, router and client certificates, users.txt and configs to $out (mTLS: $mtls)"
