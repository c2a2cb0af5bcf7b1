# docker compose up --build   ->  http://127.0.0.1:8000/
services:
  camsensor:
    build: .
    image: camsensor:latest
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
    healthcheck:
      test: ["CMD", "python", "-c", "import urllib.request; urllib.request.urlopen('http://127.0.0.1:8000/api/health', timeout=4)"]
      interval: 30s
      timeout: 5s
      start_period: 20s
      retries: 3
    restart: unless-stopped

volumes:
  camsensor-data:
