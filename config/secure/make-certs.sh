#!/usr/bin/env bash
# Makes the certificates and credentials of the secure competition set-up (README, "Secure
# set-up"), one bundle per device, so that each device gets only what it needs:
#
#   OUT_DIR/ca/       ca.pem, ca-key.pem            the CA: keep it off every device
#   OUT_DIR/server/   ca.pem, server.pem, server-key.pem, credentials.txt (user:password of
#                     every client: Zenoh's dictionary)
#   OUT_DIR/rN/       ca.pem, rN.pem, rN-key.pem, rN.password   (robot rN: its own key and
#                     password, never the CA key or another's)
#   OUT_DIR/viewer/   ca.pem, viewer.pem, viewer-key.pem, viewer.password
#
# Folders are 0700 and files 0600 (the umask is set before anything is created). A robot's
# certificate has its robot id as common name (Zenoh's access control matches it). Keys are
# EC P-256, certificates valid 365 days. Needs openssl.
#
#   config/secure/make-certs.sh OUT_DIR [ROBOTS (default 7)] [SERVER_NAMES (default localhost,127.0.0.1)]
#   config/secure/make-certs.sh --revoke OUT_DIR ROBOT
#
# --revoke removes ROBOT's line from server/credentials.txt and deletes its bundle: once the
# server is restarted with that dictionary, the robot cannot authenticate, whatever its
# certificate (Zenoh checks the certificate and the password on every connection; it reads
# no revocation list). Restart the server to apply it.
set -euo pipefail
umask 077

key() { openssl genpkey -algorithm EC -pkeyopt ec_paramgen_curve:P-256 -out "$1" 2>/dev/null; }

if [ "${1:-}" = "--revoke" ]; then
  out=${2:?usage: make-certs.sh --revoke OUT_DIR ROBOT}
  robot=${3:?usage: make-certs.sh --revoke OUT_DIR ROBOT}
  creds="$out/server/credentials.txt"
  [ -f "$creds" ] || { echo "make-certs.sh: no $creds" >&2; exit 1; }
  grep -q "^$robot:" "$creds" || { echo "make-certs.sh: $robot is not in $creds" >&2; exit 1; }
  grep -v "^$robot:" "$creds" > "$creds.new" || true
  chmod 600 "$creds.new"
  mv "$creds.new" "$creds"
  rm -rf "${out:?}/${robot:?}"
  echo "$robot revoked: its password is gone from $creds; restart the server to apply it"
  exit 0
fi

out=${1:?usage: make-certs.sh OUT_DIR [ROBOTS] [SERVER_NAMES]}
robots=${2:-7}
names=${3:-localhost,127.0.0.1}
mkdir -p "$out"
chmod 700 "$out"
out=$(cd "$out" && pwd)
work=$(mktemp -d)
trap 'rm -rf "$work"' EXIT

# bundle NAME: a fresh 0700 folder OUT_DIR/NAME holding the CA certificate.
bundle() {
  rm -rf "${out:?}/$1"
  mkdir -m 700 "$out/$1"
  [ "$1" = ca ] || cp "$out/ca/ca.pem" "$out/$1/ca.pem"
}

bundle ca
key "$out/ca/ca-key.pem"
openssl req -x509 -new -key "$out/ca/ca-key.pem" -sha256 -days 365 -subj "/CN=cartomatic-ca" \
  -addext "basicConstraints=critical,CA:TRUE" -addext "keyUsage=critical,keyCertSign,cRLSign" \
  -out "$out/ca/ca.pem" 2>/dev/null

san=""
IFS=',' read -ra parts <<< "$names"
for n in "${parts[@]}"; do
  if [[ $n =~ ^[0-9.]+$ || $n == *:* ]]; then san+="IP:$n,"; else san+="DNS:$n,"; fi
done
san=${san%,}

# leaf NAME CN SAN EKU: NAME.pem and NAME-key.pem in bundle NAME.
leaf() {
  bundle "$1"
  key "$out/$1/$1-key.pem"
  openssl req -new -key "$out/$1/$1-key.pem" -subj "/CN=$2" -out "$work/$1.csr" 2>/dev/null
  {
    echo "basicConstraints=critical,CA:FALSE"
    echo "keyUsage=critical,digitalSignature,keyEncipherment"
    echo "extendedKeyUsage=$4"
    [ -n "$3" ] && echo "subjectAltName=$3"
  } > "$work/$1.ext"
  openssl x509 -req -in "$work/$1.csr" -CA "$out/ca/ca.pem" -CAkey "$out/ca/ca-key.pem" \
    -CAcreateserial -CAserial "$work/ca.srl" -sha256 -days 365 -extfile "$work/$1.ext" \
    -out "$out/$1/$1.pem" 2>/dev/null
}

# client NAME EKU-SAN: a client bundle with its own password, and its line for the server.
client() {
  leaf "$1" "$1" "DNS:$1" clientAuth
  pw=$(openssl rand -hex 16)
  echo "$pw" > "$out/$1/$1.password"
  echo "$1:$pw" >> "$work/credentials.txt"
}

leaf server cartomatic-server "$san" serverAuth,clientAuth
: > "$work/credentials.txt"
for i in $(seq 1 "$robots"); do
  client "r$i"
done
client viewer
cp "$work/credentials.txt" "$out/server/credentials.txt"
chmod -R go-rwx "$out"
echo "bundles for the server, $robots robots and a viewer in $out (the CA in $out/ca: keep it off the devices)"
