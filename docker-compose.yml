# docker compose up --build                    ->  http://127.0.0.1:8000/ (analyses in local processes)
# docker compose --profile cluster up --build  ->  also http://127.0.0.1:8001/, whose analyses run on a
#   Dask scheduler and two workers sharing its data volume (docs/scaling.md); `docker compose
#   --profile cluster up camsensor-cluster` starts only that one and its cluster.
#   The cluster speaks mutual TLS only: whoever can talk to a Dask scheduler runs code on its workers
#   and in the server (docs/security.md). Make its certificates once, before the first `up`:
#     bash scripts/dask_tls.sh dask-tls     (the containers read them as uid 1000: `sudo chown -R 1000
#                                            dask-tls` if yours differs)
x-camsensor: &camsensor
  build: .
  image: camsensor:latest
  healthcheck:
    test: ["CMD", "python", "-c", "import urllib.request; urllib.request.urlopen('http://127.0.0.1:8000/api/health', timeout=4)"]
    interval: 30s
    timeout: 5s
    start_period: 20s
    retries: 3
  restart: unless-stopped

services:
  camsensor:
    <<: *camsensor
    ports:
      - "127.0.0.1:8000:8000"        # this machine only; use "8000:8000" to share with your network
    environment:
      CAMSENSOR_HOST: 0.0.0.0        # bind all interfaces *inside* the container (explicit on purpose)
      CAMSENSOR_PORT: "8000"
      CAMSENSOR_DATA_DIR: /data
      CAMSENSOR_DEMO: "on"
      # CAMSENSOR_API_TOKEN: change-me   # require "Authorization: Bearer change-me" on /api/*
      # CAMSENSOR_WORKERS: "4"           # analysis processes (default: the cores the container may use)
    volumes:
      - camsensor-data:/data

  # --- profile "cluster": the same service with its work on Dask -------------------------------
  camsensor-cluster:
    <<: *camsensor
    profiles: [cluster]
    ports:
      - "127.0.0.1:8001:8000"
    environment:
      CAMSENSOR_HOST: 0.0.0.0
      CAMSENSOR_PORT: "8000"
      CAMSENSOR_DATA_DIR: /data      # one data dir per server: this one has its own volume
      CAMSENSOR_DEMO: "on"
      CAMSENSOR_DASK_SCHEDULER: tls://dask-scheduler:8786
      CAMSENSOR_DASK_TLS_CA_FILE: /tls/ca.pem          # scripts/dask_tls.sh: only this CA's certificates join
      CAMSENSOR_DASK_TLS_CERT: /tls/camsensor.pem
      CAMSENSOR_DASK_TLS_KEY: /tls/camsensor-key.pem
      CAMSENSOR_DASK_DATA: shared    # the workers mount the same volume at the same path
    volumes:
      - camsensor-cluster-data:/data
      - ./dask-tls:/tls:ro
    depends_on: [dask-scheduler]

  dask-scheduler:
    build: .                         # the camsensor image: the workers need camsensor itself
    image: camsensor:latest
    profiles: [cluster]
    # TLS only, and only members with a certificate of the CA (its port is not published either)
    command: ["dask", "scheduler", "--host", "tls://0.0.0.0", "--port", "8786", "--dashboard-address", ":8787",
              "--tls-ca-file", "/tls/ca.pem", "--tls-cert", "/tls/scheduler.pem", "--tls-key", "/tls/scheduler-key.pem"]
    volumes:
      - ./dask-tls:/tls:ro
    ports:
      - "127.0.0.1:8787:8787"        # Dask's own dashboard (task stream, workers; it runs no code)
    healthcheck:
      disable: true                  # the image's check asks camsensor's /api/health, not served here
    restart: unless-stopped

  dask-worker:
    build: .
    image: camsensor:latest
    profiles: [cluster]
    command: ["dask", "worker", "tls://dask-scheduler:8786", "--nworkers", "1", "--nthreads", "1",
              "--tls-ca-file", "/tls/ca.pem", "--tls-cert", "/tls/worker.pem", "--tls-key", "/tls/worker-key.pem"]
    deploy:
      replicas: 2                    # more: docker compose --profile cluster up --scale dask-worker=4
    volumes:
      - camsensor-cluster-data:/data:ro # read the images where they are stored (never written by a worker)
      - ./dask-tls:/tls:ro
    depends_on: [dask-scheduler]
    healthcheck:
      disable: true
    restart: unless-stopped

volumes:
  camsensor-data:
  camsensor-cluster-data:
