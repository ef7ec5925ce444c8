"""frde service: HTTP API, durable job store, workers and the command line."""
