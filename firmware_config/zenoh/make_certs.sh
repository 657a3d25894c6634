#!/bin/sh
# Make a small CA and a robot (or router) certificate for Zenoh TLS (robot-secure.json5,
# router-secure.json5). A CA already in DIR is reused, so a fleet's robots and routers share it.
# usage: firmware_config/zenoh/make_certs.sh DIR [HOSTNAME] [IP] [NAME]
#   NAME (default robot): the files NAME.pem / NAME-key.pem, e.g. `router` for router-secure.json5
set -eu
dir=${1:?usage: make_certs.sh DIR [HOSTNAME] [IP] [NAME]}
host=${2:-mobe.local}
ip=${3:-127.0.0.1}
name=${4:-robot}
mkdir -p "$dir"
cd "$dir"
if [ ! -f ca.pem ] || [ ! -f ca-key.pem ]; then
  openssl req -x509 -newkey rsa:2048 -nodes -days 3650 -subj "/CN=semloc-ca" \
    -keyout ca-key.pem -out ca.pem 2>/dev/null
fi
openssl req -newkey rsa:2048 -nodes -subj "/CN=$host" -keyout "$name-key.pem" -out "$name.csr" 2>/dev/null
printf "subjectAltName=DNS:%s,DNS:localhost,IP:%s\n" "$host" "$ip" > "$name.ext"
openssl x509 -req -in "$name.csr" -CA ca.pem -CAkey ca-key.pem -CAcreateserial -days 825 \
  -extfile "$name.ext" -out "$name.pem" 2>/dev/null
rm -f "$name.csr" "$name.ext" ca.srl
chmod 600 ca-key.pem "$name-key.pem"
echo "CA ca.pem, $name certificate $name.pem / $name-key.pem for $host ($ip) in $dir"
