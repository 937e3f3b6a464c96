#!/usr/bin/env bash
# Makes the certificates and credentials of the secure competition set-up (README, "Secure
# set-up"): a certificate authority, the server's certificate (for the names and addresses
# robots connect to), one client certificate per robot whose common name is its robot id
# (Zenoh's access control matches it), one for the mapping team's viewer, and the server's
# user/password dictionary with a random password per robot.
#
#   config/secure/make-certs.sh OUT_DIR [ROBOTS (default 7)] [SERVER_NAMES (default localhost,127.0.0.1)]
#
# Writes OUT_DIR/ca.pem, server.pem + server-key.pem, rN.pem + rN-key.pem, viewer.pem +
# viewer-key.pem (PKCS#8), credentials.txt (user:password per line, for the server) and rN.password /
# viewer.password (each client's own). Keys are EC P-256, certificates valid 365 days.
# Needs openssl. Keep OUT_DIR private: it holds every key.
set -euo pipefail

out=${1:?usage: make-certs.sh OUT_DIR [ROBOTS] [SERVER_NAMES]}
robots=${2:-7}
names=${3:-localhost,127.0.0.1}
mkdir -p "$out"
cd "$out"
umask 077

key() { openssl genpkey -algorithm EC -pkeyopt ec_paramgen_curve:P-256 -out "$1" 2>/dev/null; }

key ca-key.pem
openssl req -x509 -new -key ca-key.pem -sha256 -days 365 -subj "/CN=cartomatic-ca" \
  -addext "basicConstraints=critical,CA:TRUE" -addext "keyUsage=critical,keyCertSign,cRLSign" \
  -out ca.pem 2>/dev/null

san=""
IFS=',' read -ra parts <<< "$names"
for n in "${parts[@]}"; do
  if [[ $n =~ ^[0-9.]+$ || $n == *:* ]]; then san+="IP:$n,"; else san+="DNS:$n,"; fi
done
san=${san%,}

# leaf NAME CN SAN EKU
leaf() {
  key "$1-key.pem"
  openssl req -new -key "$1-key.pem" -subj "/CN=$2" -out "$1.csr" 2>/dev/null
  {
    echo "basicConstraints=critical,CA:FALSE"
    echo "keyUsage=critical,digitalSignature,keyEncipherment"
    echo "extendedKeyUsage=$4"
    [ -n "$3" ] && echo "subjectAltName=$3"
  } > "$1.ext"
  openssl x509 -req -in "$1.csr" -CA ca.pem -CAkey ca-key.pem -CAcreateserial -sha256 \
    -days 365 -extfile "$1.ext" -out "$1.pem" 2>/dev/null
  rm -f "$1.csr" "$1.ext"
}

leaf server cartomatic-server "$san" serverAuth,clientAuth
: > credentials.txt
for i in $(seq 1 "$robots"); do
  leaf "r$i" "r$i" "DNS:r$i" clientAuth
  pw=$(openssl rand -hex 16)
  echo "$pw" > "r$i.password"
  echo "r$i:$pw" >> credentials.txt
done
leaf viewer viewer "DNS:viewer" clientAuth
pw=$(openssl rand -hex 16)
echo "$pw" > viewer.password
echo "viewer:$pw" >> credentials.txt
rm -f ca.srl
echo "certificates and credentials for $robots robots and a viewer in $out"
