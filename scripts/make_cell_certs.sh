#!/usr/bin/env bash
# Generate the TLS material of one tracecell cell with openssl (see docs/security.md).
#
#   scripts/make_cell_certs.sh OUT_DIR SERVER_SAN NAME...
#
#   OUT_DIR     folder for the files (created; an existing ca.crt/ca.key there is reused, so
#               running it again with new names only adds certificates signed by the same CA)
#   SERVER_SAN  subjectAltName of the router's certificate: every name/address clients use to
#               reach it, e.g. "DNS:cell1-router.example,IP:192.168.1.10" (clients check it)
#   NAME...     one client certificate per name (CN=NAME, clientAuth), e.g. daemon operator1 viewer1
#
# Writes ca.crt/ca.key (the cell's CA), router.crt/router.key (serverAuth+clientAuth, CN=router)
# and NAME.crt/NAME.key. Keys are EC P-256 in PKCS#8, mode 600; certificates mode 644.
# The CA key signs everything: keep it off the cell PC (only ca.crt is installed there).
set -euo pipefail

if [ "$#" -lt 2 ]; then
  sed -n '2,14p' "$0" >&2
  exit 2
fi
out=$1
server_san=$2
shift 2
days=${CERT_DAYS:-825}

mkdir -p "$out"
umask 077
cd "$out"

new_key() {  # new_key FILE: an EC P-256 private key (PKCS#8 PEM)
  openssl genpkey -algorithm EC -pkeyopt ec_paramgen_curve:P-256 -out "$1" 2>/dev/null
}

sign() {  # sign NAME CN EXTENSIONS: NAME.key + a certificate NAME.crt signed by the CA
  new_key "$1.key"
  openssl req -new -key "$1.key" -subj "/CN=$2" -out "$1.csr"
  printf '%s\n' "$3" >"$1.ext"
  openssl x509 -req -in "$1.csr" -CA ca.crt -CAkey ca.key -CAcreateserial -days "$days" \
    -sha256 -extfile "$1.ext" -out "$1.crt" 2>/dev/null
  rm -f "$1.csr" "$1.ext"
  chmod 600 "$1.key"
  chmod 644 "$1.crt"
}

if [ ! -s ca.crt ] || [ ! -s ca.key ]; then
  new_key ca.key
  openssl req -x509 -new -key ca.key -subj "/CN=tracecell cell CA" -days 3650 -sha256 \
    -addext "basicConstraints=critical,CA:TRUE" -addext "keyUsage=critical,keyCertSign,cRLSign" \
    -out ca.crt
  chmod 600 ca.key
  chmod 644 ca.crt
fi

leaf="basicConstraints=critical,CA:FALSE
keyUsage=critical,digitalSignature"
sign router router "$leaf
extendedKeyUsage=serverAuth,clientAuth
subjectAltName=$server_san"
for name in "$@"; do
  case $name in
    router | ca | *[!A-Za-z0-9_.-]*) echo "bad client name: $name" >&2; exit 2 ;;
  esac
  sign "$name" "$name" "$leaf
extendedKeyUsage=clientAuth"
done
rm -f ca.srl
echo "certificates in $(pwd): ca.crt router.crt $(printf '%s.crt ' "$@")"
