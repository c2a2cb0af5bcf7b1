#!/usr/bin/env bash
# Certificates for a Dask cluster that only camsensor and its own workers can join (mutual TLS,
# docs/scaling.md): `bash scripts/dask_tls.sh DIR [HOST ...]` writes into DIR
#   ca.pem                      the certificate authority every member trusts (keep ca-key.pem private)
#   scheduler.pem/-key.pem      for `dask scheduler --tls-ca-file ca.pem --tls-cert scheduler.pem --tls-key scheduler-key.pem`
#   worker.pem/-key.pem         for `dask worker tls://SCHEDULER:8786 --tls-ca-file ca.pem --tls-cert worker.pem --tls-key worker-key.pem`
#   camsensor.pem/-key.pem      for the server: CAMSENSOR_DASK_TLS_CA_FILE/_CERT/_KEY
# Each member must present a certificate signed by this CA, so reaching the scheduler's port is
# not enough to join. HOST names (default: localhost, 127.0.0.1 and dask-scheduler, compose's
# name) go into the certificates' subjectAltName. Needs the openssl command. Existing files are kept.
set -euo pipefail
DIR=${1:?usage: dask_tls.sh DIR [HOST ...]}
shift || true
HOSTS=("$@")
(( ${#HOSTS[@]} )) || HOSTS=(localhost 127.0.0.1 dask-scheduler)
DAYS=${DAYS:-825}
mkdir -p "$DIR"
cd "$DIR"
umask 077
SAN=""
for h in "${HOSTS[@]}"; do
  if [[ $h =~ ^[0-9.]+$ || $h == *:* ]]; then SAN+="IP:$h,"; else SAN+="DNS:$h,"; fi
done
SAN=${SAN%,}
if [[ ! -f ca.pem ]]; then
  openssl req -x509 -newkey rsa:3072 -nodes -keyout ca-key.pem -out ca.pem -days "$DAYS" \
    -subj "/CN=camsensor dask CA" -addext "basicConstraints=critical,CA:TRUE" \
    -addext "keyUsage=critical,keyCertSign,cRLSign" 2>/dev/null
fi
for role in scheduler worker camsensor; do
  [[ -f $role.pem ]] && continue
  openssl req -newkey rsa:3072 -nodes -keyout "$role-key.pem" -out "$role.csr" -subj "/CN=camsensor dask $role" 2>/dev/null
  printf 'subjectAltName=%s\nextendedKeyUsage=serverAuth,clientAuth\nbasicConstraints=CA:FALSE\n' "$SAN" > "$role.ext"
  openssl x509 -req -in "$role.csr" -CA ca.pem -CAkey ca-key.pem -CAcreateserial -out "$role.pem" -days "$DAYS" \
    -extfile "$role.ext" 2>/dev/null
  rm -f "$role.csr" "$role.ext"
done
chmod 644 ca.pem scheduler.pem worker.pem camsensor.pem
echo "dask_tls: certificates in $DIR (CA: ca.pem; keep ca-key.pem off the cluster)" >&2
