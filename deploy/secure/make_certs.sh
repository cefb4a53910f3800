#!/usr/bin/env bash
# Make the certificates of a secured handmap graph with the openssl CLI: one CA, one certificate per router and one
# client certificate per role. The client certificate's common name (CN) IS the role: the routers' access control
# (router.json5) grants puts by CN, so whoever holds mapper.key may publish commands and nobody else may.
#
#   deploy/secure/make_certs.sh OUT_DIR [ROUTER=SAN[,SAN...] ...]
#
#   OUT_DIR   where ca.pem, <name>.pem and <name>.key go (created; an existing ca.pem/ca.key there is reused, so
#             running it again adds or renews leaf certificates under the same CA)
#   ROUTER    a router name (its CN, listed in router.json5's "routers" subject) and the names clients use to reach
#             it, as openssl subjectAltName entries; default: router-a=DNS:localhost,IP:127.0.0.1
#             router-b=DNS:localhost,IP:127.0.0.2 (the loopback "hosts" of the tests)
#
#   CLIENTS   environment, space-separated roles [source mapper sim recorder metrics operator]
#   DAYS      environment, validity of the leaf certificates in days [825]
#
# Example for two real hosts:
#   deploy/secure/make_certs.sh /etc/handmap/certs router-a=DNS:lab-a.local,IP:192.168.1.10 \
#       router-b=DNS:lab-b.local,IP:192.168.1.20
# then copy ca.pem plus only the keys a host needs to that host (a host running the mapper gets mapper.{pem,key}).
set -euo pipefail

out=${1:?usage: make_certs.sh OUT_DIR [ROUTER=SAN[,SAN...] ...]}
shift
routers=("$@")
[ ${#routers[@]} -gt 0 ] || routers=("router-a=DNS:localhost,IP:127.0.0.1" "router-b=DNS:localhost,IP:127.0.0.2")
read -r -a clients <<<"${CLIENTS:-source mapper sim recorder metrics operator}"
days=${DAYS:-825}

command -v openssl >/dev/null || { echo "make_certs.sh: openssl not found" >&2; exit 1; }
mkdir -p "$out"
umask 077  # private keys readable by their owner only
ext=$(mktemp)
trap 'rm -f "$ext" "$out"/*.csr' EXIT

key() {  # EC P-256 in PKCS#8, which rustls (Zenoh's TLS) reads
    openssl genpkey -algorithm EC -pkeyopt ec_paramgen_curve:P-256 -out "$1" 2>/dev/null
}

if [ ! -f "$out/ca.pem" ] || [ ! -f "$out/ca.key" ]; then
    key "$out/ca.key"
    openssl req -x509 -new -key "$out/ca.key" -sha256 -days 3650 -subj "/CN=handmap-ca" \
        -addext "basicConstraints=critical,CA:TRUE" -addext "keyUsage=critical,keyCertSign,cRLSign" \
        -out "$out/ca.pem" 2>/dev/null
fi

# leaf NAME SAN: a certificate with CN=NAME, usable both to accept connections (routers listen) and to open them
# (clients, and a router linking to another router), so one certificate serves every link of its holder.
leaf() {
    local name=$1 san=$2
    key "$out/$name.key"
    openssl req -new -key "$out/$name.key" -subj "/CN=$name" -out "$out/$name.csr" 2>/dev/null
    printf '%s\n' "basicConstraints=critical,CA:FALSE" "keyUsage=critical,digitalSignature" \
        "extendedKeyUsage=serverAuth,clientAuth" "subjectAltName=$san" >"$ext"
    openssl x509 -req -in "$out/$name.csr" -CA "$out/ca.pem" -CAkey "$out/ca.key" -CAcreateserial \
        -sha256 -days "$days" -extfile "$ext" -out "$out/$name.pem" 2>/dev/null
    echo "$out/$name.pem  CN=$name  $san"
}

for spec in "${routers[@]}"; do
    name=${spec%%=*}
    san=${spec#*=}
    [ "$san" != "$spec" ] || { echo "make_certs.sh: router $spec: expected NAME=SAN[,SAN...]" >&2; exit 1; }
    leaf "$name" "$san"
done
for role in "${clients[@]}"; do
    leaf "$role" "DNS:$role"
done
chmod 644 "$out"/*.pem
