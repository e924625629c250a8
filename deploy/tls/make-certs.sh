#!/usr/bin/env bash
# Makes the cluster's mutual-TLS material with openssl: one CA and, per role, a key and a
# CA-signed certificate whose common name is the role (router, coordinator, worker, client).
# The zenoh access-control rules (deploy/zenoh/router.json5) key on those common names.
#
#   deploy/tls/make-certs.sh [options] OUT_DIR
#
# Options:
#   --ca-cn NAME    common name of the CA (default dnaas-ca). A second, unrelated CA for
#                   tests: run again into another OUT_DIR with another --ca-cn.
#   --san LIST      extra subjectAltName entries of every certificate, comma-separated
#                   (default DNS:localhost,IP:127.0.0.1). The router's (and a routing
#                   coordinator's) must name the host the others dial, e.g.
#                   --san DNS:router.example.net,IP:10.0.0.1
#   --roles LIST    space-separated common names to issue (default
#                   "router coordinator worker client"); any name works, but only those in
#                   the ACL get anything.
#   --days N        validity of the role certificates in days (default 365; the CA: 3650)
#   --new-ca        make a new CA even when OUT_DIR/ca.key exists. Without it an existing CA
#                   is reused, so running the script again re-issues (rotates) the role
#                   certificates under the same CA.
#
# Output (keys are mode 0600): OUT_DIR/ca.pem ca.key, and ROLE.pem ROLE.key per role.
# Keys are EC P-256 in PKCS#8; certificates carry serverAuth and clientAuth.
set -euo pipefail

ca_cn=dnaas-ca
san="DNS:localhost,IP:127.0.0.1"
roles="router coordinator worker client"
days=365
new_ca=0
out=""

die() { echo "make-certs.sh: $*" >&2; exit 2; }

while [ $# -gt 0 ]; do
  case "$1" in
    --ca-cn) [ $# -ge 2 ] || die "--ca-cn needs a value"; ca_cn=$2; shift 2 ;;
    --san) [ $# -ge 2 ] || die "--san needs a value"; san=$2; shift 2 ;;
    --roles) [ $# -ge 2 ] || die "--roles needs a value"; roles=$2; shift 2 ;;
    --days) [ $# -ge 2 ] || die "--days needs a value"; days=$2; shift 2 ;;
    --new-ca) new_ca=1; shift ;;
    -h|--help) sed -n '2,26p' "$0"; exit 0 ;;
    -*) die "unknown option $1 (see --help)" ;;
    *) [ -z "$out" ] || die "one OUT_DIR only (got $out and $1)"; out=$1; shift ;;
  esac
done
[ -n "$out" ] || die "usage: make-certs.sh [options] OUT_DIR (see --help)"
case "$days" in ''|*[!0-9]*) die "--days must be a positive number, got '$days'" ;; esac
[ "$days" -ge 1 ] || die "--days must be at least 1"
command -v openssl >/dev/null || die "openssl is not installed"
for r in $roles; do
  case "$r" in *[!A-Za-z0-9._-]*) die "role '$r': use letters, digits, '.', '_' or '-'" ;; esac
done

mkdir -p "$out"
umask 077
tmp=$(mktemp -d)
trap 'rm -rf "$tmp"' EXIT

if [ "$new_ca" = 1 ] || [ ! -s "$out/ca.key" ] || [ ! -s "$out/ca.pem" ]; then
  openssl genpkey -algorithm EC -pkeyopt ec_paramgen_curve:prime256v1 -out "$out/ca.key" 2>/dev/null
  openssl req -x509 -new -key "$out/ca.key" -sha256 -days 3650 -subj "/CN=$ca_cn" \
    -addext "basicConstraints=critical,CA:TRUE" \
    -addext "keyUsage=critical,keyCertSign,cRLSign" \
    -addext "subjectKeyIdentifier=hash" \
    -out "$out/ca.pem"
  echo "make-certs.sh: new CA $ca_cn in $out/ca.pem"
else
  echo "make-certs.sh: reusing the CA in $out/ca.pem (--new-ca to replace it)"
fi

for r in $roles; do
  cat > "$tmp/$r.ext" <<EXT
basicConstraints=critical,CA:FALSE
keyUsage=critical,digitalSignature
extendedKeyUsage=serverAuth,clientAuth
subjectAltName=DNS:$r,$san
subjectKeyIdentifier=hash
authorityKeyIdentifier=keyid
EXT
  openssl genpkey -algorithm EC -pkeyopt ec_paramgen_curve:prime256v1 -out "$out/$r.key" 2>/dev/null
  openssl req -new -key "$out/$r.key" -subj "/CN=$r" -out "$tmp/$r.csr"
  openssl x509 -req -in "$tmp/$r.csr" -CA "$out/ca.pem" -CAkey "$out/ca.key" \
    -set_serial "0x$(openssl rand -hex 16)" -sha256 -days "$days" \
    -extfile "$tmp/$r.ext" -out "$out/$r.pem" 2>/dev/null
  openssl verify -CAfile "$out/ca.pem" "$out/$r.pem" >/dev/null \
    || die "the certificate of $r does not verify against $out/ca.pem"
  echo "make-certs.sh: $out/$r.pem (CN=$r, SAN DNS:$r,$san, $days days)"
done
chmod 0644 "$out"/*.pem
