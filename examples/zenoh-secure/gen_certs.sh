#!/usr/bin/env bash
# Generate the example PKI of examples/zenoh-secure with openssl (EC P-256, 2 years):
#   ca.pem / ca.key            the lab's certificate authority (keep ca.key offline)
#   server.pem / server.key    the cueing server (SAN: localhost, 127.0.0.1)
#   simulator.pem / .key       the driving simulator (client certificate, CN=simulator)
#   operator.pem / .key        the operator console (client certificate, CN=operator)
#   platform.pem / .key        the motion platform controller (client certificate, CN=platform)
#   rogue-ca.pem, rogue.pem/.key  a certificate from ANOTHER CA (for the refusal test)
# Usage: gen_certs.sh [OUT_DIR]   (default: ./certs)
set -euo pipefail
out="${1:-certs}"
mkdir -p "$out"
cd "$out"
days=730
key() { openssl genpkey -algorithm EC -pkeyopt ec_paramgen_curve:P-256 -out "$1" 2>/dev/null; }
ca() {  # ca NAME CN
  key "$1.key"
  openssl req -x509 -new -key "$1.key" -sha256 -days "$days" -subj "/CN=$2" \
    -addext "basicConstraints=critical,CA:TRUE" -addext "keyUsage=critical,keyCertSign,cRLSign" \
    -out "$1.pem"
}
leaf() {  # leaf NAME CN CA EXT
  key "$1.key"
  openssl req -new -key "$1.key" -subj "/CN=$2" -out "$1.csr"
  printf '%s\n' "$4" > "$1.ext"
  openssl x509 -req -in "$1.csr" -CA "$3.pem" -CAkey "$3.key" -CAcreateserial -sha256 \
    -days "$days" -extfile "$1.ext" -out "$1.pem" 2>/dev/null
  rm -f "$1.csr" "$1.ext"
}
client_ext="basicConstraints=CA:FALSE
keyUsage=critical,digitalSignature
extendedKeyUsage=clientAuth"
ca ca "mca example CA"
leaf server localhost ca "basicConstraints=CA:FALSE
keyUsage=critical,digitalSignature
extendedKeyUsage=serverAuth,clientAuth
subjectAltName=DNS:localhost,IP:127.0.0.1"
for who in simulator operator platform; do leaf "$who" "$who" ca "$client_ext"; done
ca rogue-ca "someone else's CA"
leaf rogue simulator rogue-ca "$client_ext"
rm -f ./*.srl
echo "certificates in $(pwd)"
