# camsensor web service: one process (uvicorn) plus a pool of analysis worker processes
# (or a Dask cluster: CAMSENSOR_DASK_SCHEDULER; the same image runs `dask scheduler` and `dask worker`).
FROM python:3.11-slim AS app

ENV PYTHONDONTWRITEBYTECODE=1 PYTHONUNBUFFERED=1 PIP_NO_CACHE_DIR=1 PIP_DISABLE_PIP_VERSION_CHECK=1
WORKDIR /app
COPY pyproject.toml README.md ./
COPY backend ./backend
COPY frontend ./frontend
RUN pip install ".[dask]" \
 && useradd --create-home --uid 1000 camsensor \
 && mkdir /data && chown camsensor /data \
 && python -c "from camsensor.vendor import bundle_version, wheel_bundle; print(bundle_version(wheel_bundle()) or '')" > /plotly-version

# The dashboard's 1.2 MB plotly.js bundle (scatter, bar, heatmap) for the version the plotly
# wheel ships, built with npm (scripts/build_plotly.sh). Best effort: without it (no network
# at build time) the server serves the wheel's 4.8 MB bundle, as it says at start-up.
FROM node:22-slim AS plotly
COPY --from=app /plotly-version /plotly-version
COPY scripts/build_plotly.sh /build_plotly.sh
RUN mkdir /out && (bash /build_plotly.sh "$(cat /plotly-version)" /out || echo "no plotly.js bundle built: the image serves the wheel's")

FROM app
COPY --from=plotly /out/ /app/frontend/vendor/

# Inside a container the service must listen on all interfaces to be reachable through the port
# mapping; the compose file publishes it on the host's loopback only.
ENV CAMSENSOR_HOST=0.0.0.0 \
    CAMSENSOR_PORT=8000 \
    CAMSENSOR_DATA_DIR=/data \
    CAMSENSOR_FRONTEND_DIR=/app/frontend
USER camsensor
VOLUME /data
EXPOSE 8000
HEALTHCHECK --interval=30s --timeout=5s --start-period=20s --retries=3 \
  CMD python -c "import os, urllib.request; urllib.request.urlopen('http://127.0.0.1:%s/api/health' % os.environ.get('CAMSENSOR_PORT', '8000'), timeout=4)"
CMD ["camsensor", "serve"]
