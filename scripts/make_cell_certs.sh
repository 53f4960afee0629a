#!/usr/bin/env bash
# Generate the TLS material of one tracecell cell with openssl (see docs/security.md).
#
#   scripts/make_cell_certs.sh [--reissue-router] OUT_DIR SERVER_SAN NAME...
#
#   OUT_DIR     folder for the files (created). Running the script again in the same folder
#               keeps what is there (the CA, the router's certificate, every client certificate)
#               and only adds the certificates of new names, signed by the same CA.
#   SERVER_SAN  subjectAltName of the router's certificate: every name/address clients use to
#               reach it, e.g. "DNS:cell1-router.example,IP:192.168.1.10" (clients check it);
#               used when the router's certificate is made (first run, or --reissue-router)
#   NAME...     one client certificate per name (CN=NAME, clientAuth): the names of the shipped
#               router config's subjects are daemon operator viewer (CN = user name)
#   --reissue-router  make a new router key and certificate (e.g. for a new SERVER_SAN)
#
# Writes ca.crt/ca.key (the cell's CA), router.crt/router.key (serverAuth+clientAuth, CN=router)
# and NAME.crt/NAME.key. Keys are EC P-256 in PKCS#8, mode 600; certificates mode 644.
# The CA key signs everything: keep it off the cell PC (only ca.crt is installed there).
set -euo pipefail

reissue_router=no
if [ "${1:-}" = "--reissue-router" ]; then
  reissue_router=yes
  shift
fi
if [ "$#" -lt 2 ]; then
  sed -n '2,19p' "$0" >&2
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

for name in "$@"; do
  case $name in
    router | ca | *[!A-Za-z0-9_.-]*) echo "bad client name: $name" >&2; exit 2 ;;
  esac
done

leaf="basicConstraints=critical,CA:FALSE
keyUsage=critical,digitalSignature"
if [ "$reissue_router" = yes ] || [ ! -s router.crt ] || [ ! -s router.key ]; then
  sign router router "$leaf
extendedKeyUsage=serverAuth,clientAuth
subjectAltName=$server_san"
  echo "router.crt: new ($server_san)"
else
  echo "router.crt: kept (--reissue-router makes a new one)"
fi
for name in "$@"; do
  if [ -s "$name.crt" ] && [ -s "$name.key" ]; then
    echo "$name.crt: kept (delete $name.crt and $name.key to re-issue it)"
    continue
  fi
  sign "$name" "$name" "$leaf
extendedKeyUsage=clientAuth"
  echo "$name.crt: new"
done
rm -f ca.srl
echo "certificates in $(pwd)"
