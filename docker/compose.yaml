# frde on a Dask cluster, on one host:
#   docker compose -f docker/compose.yaml up -d --build --scale worker=4
# api: the HTTP service (http://127.0.0.1:8000); scheduler: the Dask scheduler (dashboard on
# http://127.0.0.1:8787); worker: Dask workers, as many as --scale worker=N. All run the same
# image and share one volume for the data dir (/data): the API keeps its SQLite store there,
# the workers write the fields there. See docs/deploy.md.
name: frde

x-frde: &frde
  image: frde:latest
  build:
    context: ..
    dockerfile: docker/Dockerfile
  volumes:
    - frde-data:/data
  environment:
    FRDE_DATA: /data
  restart: unless-stopped

services:
  scheduler:
    <<: *frde
    command: ["dask", "scheduler", "--host", "0.0.0.0", "--port", "8786",
              "--dashboard-address", ":8787"]
    ports:
      - "127.0.0.1:8787:8787"  # the Dask dashboard, loopback only
    healthcheck:
      test: ["CMD", "python", "-c",
             "import urllib.request; urllib.request.urlopen('http://127.0.0.1:8787/health', timeout=4)"]
      interval: 10s
      timeout: 5s
      retries: 3
      start_period: 10s

  worker:
    <<: *frde
    # one solve per worker process; the nanny restarts a worker that dies or exceeds its memory
    command: ["dask", "worker", "tcp://scheduler:8786", "--nthreads", "1",
              "--memory-limit", "${FRDE_WORKER_MEMORY:-4GiB}", "--dashboard-address", ":8789"]
    environment:
      FRDE_DATA: /data
      OMP_NUM_THREADS: "1"
      MKL_NUM_THREADS: "1"
      OPENBLAS_NUM_THREADS: "1"
    depends_on:
      scheduler:
        condition: service_healthy
    healthcheck:
      test: ["CMD", "python", "-c",
             "import urllib.request; urllib.request.urlopen('http://127.0.0.1:8789/health', timeout=4)"]
      interval: 10s
      timeout: 5s
      retries: 3
      start_period: 10s

  api:
    <<: *frde
    command: ["frde", "serve", "--dask", "tcp://scheduler:8786", "--host", "0.0.0.0"]
    environment:
      FRDE_DATA: /data
      FRDE_TOKEN: ${FRDE_TOKEN:-}  # set it before publishing the port beyond this host
    ports:
      - "127.0.0.1:8000:8000"  # loopback only; see docs/deploy.md to expose it
    depends_on:
      scheduler:
        condition: service_healthy
    healthcheck:
      test: ["CMD", "python", "-c",
             "import urllib.request; urllib.request.urlopen('http://127.0.0.1:8000/healthz', timeout=4)"]
      interval: 10s
      timeout: 5s
      retries: 3
      start_period: 20s

volumes:
  frde-data: {}
