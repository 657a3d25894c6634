#!/bin/sh
# Make a small CA and a robot certificate for Zenoh TLS (robot-secure.json5).
# usage: firmware_config/zenoh/make_certs.sh DIR [ROBOT_HOSTNAME] [IP]
set -eu
dir=${1:?usage: make_certs.sh DIR [ROBOT_HOSTNAME] [IP]}
host=${2:-mobe.local}
ip=${3:-127.0.0.1}
mkdir -p "$dir"
cd "$dir"
openssl req -x509 -newkey rsa:2048 -nodes -days 3650 -subj "/CN=semloc-ca" \
  -keyout ca-key.pem -out ca.pem 2>/dev/null
openssl req -newkey rsa:2048 -nodes -subj "/CN=$host" -keyout robot-key.pem -out robot.csr 2>/dev/null
printf "subjectAltName=DNS:%s,DNS:localhost,IP:%s\n" "$host" "$ip" > robot.ext
openssl x509 -req -in robot.csr -CA ca.pem -CAkey ca-key.pem -CAcreateserial -days 825 \
  -extfile robot.ext -out robot.pem 2>/dev/null
rm -f robot.csr robot.ext ca.srl
chmod 600 ca-key.pem robot-key.pem
echo "CA ca.pem, robot certificate robot.pem / robot-key.pem for $host ($ip) in $dir"
