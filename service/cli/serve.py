"""``frde serve`` (the HTTP API plus N worker processes) and ``frde worker`` (more workers on the
same data dir, from another terminal or machine). With ``--dask ADDRESS`` the workers are
dispatcher threads that send the solves to a Dask cluster (``service.dask_executor``)."""

from __future__ import annotations

import argparse
import logging
import os
import signal
import sys
import threading
from typing import TYPE_CHECKING

if TYPE_CHECKING:  # the settings (pydantic-settings) load when a command runs, not at `frde`
    from frde.service.settings import Settings

log = logging.getLogger("frde.serve")


def _default_workers() -> int:
    return max(1, (os.cpu_count() or 2) - 1)


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("serve", help="run the HTTP job service and its workers")
    p.add_argument(
        "--host",
        default=None,
        help="bind address (also FRDE_HOST; default 127.0.0.1: loopback only)",
    )
    p.add_argument("--port", type=int, default=8000, help="TCP port (default 8000)")
    p.add_argument(
        "--workers", type=int, default=None, help="worker processes (default: cores - 1, >= 1)"
    )
    p.add_argument("--data", default=None, help="data dir: store + fields (default ./frde-data)")
    p.add_argument(
        "--token",
        nargs="?",
        const="",
        default=None,
        help="require 'Authorization: Bearer TOKEN' (also FRDE_TOKEN); "
        "without a value, generate one and print it",
    )
    p.add_argument("--dask", metavar="ADDRESS", default=None, help=DASK_HELP)
    p.add_argument(
        "--max-data-gb",
        type=float,
        default=None,
        metavar="GB",
        help="refuse new jobs (507) once the data dir holds this many GB (also FRDE_MAX_DATA_GB)",
    )
    p.add_argument(
        "--allow-geo",
        action="store_true",
        default=None,
        help="accept .geo uploads (also FRDE_ALLOW_GEO=1): a safe subset of gmsh's language, "
        "meshed in a sandboxed child process; off by default (.msh is always accepted)",
    )
    p.add_argument(
        "--allowed-host",
        action="append",
        default=[],
        metavar="NAME",
        help="a host name the server answers to besides the bound address and localhost "
        "(repeatable; also FRDE_ALLOWED_HOSTS=a,b); other Host headers get 400",
    )
    p.set_defaults(func=serve)

    w = sub.add_parser("worker", help="run workers against an existing data dir")
    w.add_argument("--data", default=None, help="data dir shared with `frde serve`")
    w.add_argument("--workers", type=int, default=None, help="worker processes (default 1)")
    w.add_argument("--dask", metavar="ADDRESS", default=None, help=DASK_HELP)
    w.set_defaults(func=worker)


SHUTDOWN_GRACE_S = 5  # open HTTP connections get this long to finish after SIGTERM/SIGINT
WORKER_STOP_S = 10.0  # workers get this long to release their jobs, then they are killed
DASK_DISPATCHERS = 32  # --dask: default most jobs in flight (dispatcher threads)
DASK_HELP = (
    "send the solves to the Dask scheduler at ADDRESS (e.g. tcp://scheduler:8786); --workers is "
    f"then the most jobs in flight (default {DASK_DISPATCHERS}), never more than the cluster's "
    "threads"
)


class WorkerPool:
    """N worker processes, restarted when one dies, stopped (gracefully) with the pool."""

    def __init__(self, settings: Settings, n: int):
        self.settings, self.n = settings, n
        import multiprocessing as mp

        self._ctx = mp.get_context("spawn")
        self._procs: list = []
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None

    def _spawn(self):
        from frde.service.runner.worker import worker_main

        proc = self._ctx.Process(
            target=worker_main,
            args=(self.settings,),
            kwargs={"parent_pid": os.getpid()},
            name="frde-worker",
        )
        proc.start()
        return proc

    def start(self) -> None:
        self._procs = [self._spawn() for _ in range(self.n)]
        self._thread = threading.Thread(target=self._watch, name="frde-pool", daemon=True)
        self._thread.start()

    def _watch(self) -> None:
        while not self._stop.wait(1.0):
            for i, proc in enumerate(self._procs):
                if not proc.is_alive() and not self._stop.is_set():
                    log.warning("worker pid %s exited (%s); starting another", proc.pid,
                                proc.exitcode)  # fmt: skip
                    self._procs[i] = self._spawn()

    def stop(self, timeout: float = 10.0) -> None:
        """SIGTERM every worker (each releases its job and exits), wait for all of them together
        for at most ``timeout`` s, then SIGKILL the rest; every one is reaped."""
        self._stop.set()
        if self._thread is not None:
            self._thread.join()
        from frde.service.runner.processes import stop_processes

        stop_processes(self._procs, timeout)

    def wait(self) -> None:
        """Block until ``request_stop`` (e.g. from a signal handler)."""
        self._stop.wait()

    def request_stop(self) -> None:
        self._stop.set()


class DaskDispatchers:
    """The ``--dask`` workers: N ``Worker`` threads in this process, sharing one Dask client.

    Each is the same ``Worker`` as a local worker process (claim with a lease, heartbeat,
    cancel, timeout, commit once), with a ``DaskExecutor`` in place of the child process; it
    claims a job only while the cluster has a free thread. Same interface as ``WorkerPool``.
    """

    def __init__(self, settings: Settings, address: str, n: int | None):
        # absolute: the Dask workers write the fields there, from their own working directory
        self.settings = settings.replace(data=settings.data.resolve())
        self.address = address
        self.n = DASK_DISPATCHERS if n is None else n
        self._stop = threading.Event()
        self._threads: list[threading.Thread] = []
        self.client = None

    def start(self) -> None:
        from distributed import Client
        from frde.service.runner.dask_executor import DaskExecutor
        from frde.service.runner.worker import Worker
        from frde.service.store import Store

        try:
            self.client = Client(self.address, set_as_default=False)
        except (OSError, TimeoutError) as exc:  # a clear one-line error, not a traceback
            raise ValueError(f"cannot reach the Dask scheduler at {self.address}: {exc}") from None
        from frde.service.runner.executor import mesh_policy

        executor = DaskExecutor(self.client, policy=mesh_policy(self.settings.limits))
        store = Store(self.settings.db_path)
        for i in range(self.n):
            worker = Worker(store, self.settings, executor)
            t = threading.Thread(target=self._run, args=(worker,), name=f"frde-dask-{i}")
            t.start()
            self._threads.append(t)

    def _run(self, worker) -> None:
        while not self._stop.is_set():
            try:
                worker.run(self._stop)
            except Exception:  # a store or scheduler error: log it, keep dispatching
                log.exception("dispatcher %s failed; restarting it", worker.id)
                self._stop.wait(1.0)

    def stop(self, timeout: float = 10.0) -> None:
        self._stop.set()
        for t in self._threads:
            t.join(timeout)
        if self.client is not None:
            self.client.close()

    def wait(self) -> None:
        self._stop.wait()

    def request_stop(self) -> None:
        self._stop.set()


def _pool(settings: Settings, n: int | None, dask: str | None, default: int):
    if n is not None and n < (0 if dask is None else 1):
        raise ValueError("--workers must be >= 0 (>= 1 with --dask)")
    if dask:
        return DaskDispatchers(settings, dask, n)
    return WorkerPool(settings, default if n is None else n)


def _settings(args: argparse.Namespace, **extra) -> Settings:
    """The ``FRDE_*`` environment with the options given on the command line on top."""
    from frde.service.settings import Settings

    return Settings.from_env(data=args.data, **extra)


def serve_settings(args: argparse.Namespace, token: str | None) -> Settings:
    """``frde serve``'s settings: the ``FRDE_*`` environment, each option given on top of its
    variable (``--allowed-host`` adds names to ``FRDE_ALLOWED_HOSTS``)."""
    env = _settings(args)
    hosts = tuple(dict.fromkeys([*env.allowed_hosts, *args.allowed_host]))
    return _settings(
        args,
        token=token,
        host=args.host,
        allow_geo=args.allow_geo,
        allowed_hosts=hosts if args.allowed_host else None,
        max_data_gb=args.max_data_gb,
    )


def serve(args: argparse.Namespace) -> int:
    import uvicorn

    class SignalledServer(uvicorn.Server):
        """uvicorn's server, remembering the signals that stopped it (``signals``)."""

        def __init__(self, config) -> None:
            super().__init__(config)
            self.signals: list[int] = []

        def handle_exit(self, sig, frame) -> None:
            self.signals.append(sig)
            super().handle_exit(sig, frame)

    from frde.service import logs
    from frde.service.api import create_app
    from frde.service.store import Store

    token = args.token
    if token == "":
        import secrets

        token = secrets.token_urlsafe(24)
        print(f"frde serve: token {token}", file=sys.stderr, flush=True)
    settings = serve_settings(args, token)
    if not 0 < args.port < 65536:
        raise ValueError("--port must be in 1..65535")
    from frde.service.paths import writable_dir

    writable_dir(settings.data, "--data (or FRDE_DATA)")  # refused now, not at the first job
    from frde.service.runner.processes import signals_ignored, sigterm_raises

    pool = _pool(settings, args.workers, args.dask, _default_workers())
    logs.configure(args.verbose)
    store = Store(settings.db_path)
    app = create_app(settings, store)
    # SIGTERM unwinds through the finally below (workers stopped, bounded, reaped) instead of
    # ending this process with its workers still running; SIGINT does so as KeyboardInterrupt.
    with sigterm_raises():
        try:
            pool.start()
            auth = "bearer token required" if settings.token else "no token"
            if settings.allow_geo:
                log.info(".geo uploads accepted (allowlist + sandboxed meshing)")
            if settings.host in ("0.0.0.0", "::") and not settings.allowed_hosts:
                log.warning(
                    "bound to all interfaces but only localhost names are allowed in Host: add "
                    "the names clients use with --allowed-host (or FRDE_ALLOWED_HOSTS)"
                )
            where = f"on the Dask cluster at {args.dask}" if args.dask else "local"
            log.info("frde serve on http://%s:%d (%d workers, %s, data %s, %s)", settings.host,
                     args.port, pool.n, where, settings.data, auth)  # fmt: skip
            config = uvicorn.Config(
                app,
                host=settings.host,
                port=args.port,
                log_level="warning",
                access_log=False,
                timeout_graceful_shutdown=SHUTDOWN_GRACE_S,  # open streams do not hold it up
            )
            server = SignalledServer(config)
            server.run()
            if signal.SIGINT in server.signals:
                # uvicorn re-raises the signal it caught, but asyncio's own SIGINT handler
                # may take it as a cancel of a task that has already finished (an exit code
                # 0 now and then): Ctrl-C ends `frde serve` as an interrupt, every time
                raise KeyboardInterrupt
        finally:
            with signals_ignored():
                pool.stop(WORKER_STOP_S)
    return 0


def worker(args: argparse.Namespace) -> int:
    from frde.service.runner.worker import worker_main
    from frde.service.store import Store

    settings = _settings(args)
    if not settings.db_path.is_file():
        raise FileNotFoundError(f"no frde store at {settings.db_path} (start `frde serve` first)")
    Store(settings.db_path)  # schema check / migration in one place
    if args.dask is None and (args.workers or 1) <= 1:
        worker_main(settings, parent_bound=False)
        return 0
    from frde.service import logs

    logs.configure(args.verbose)
    pool = _pool(settings, args.workers, args.dask, 1)
    pool.start()
    for sig in (signal.SIGTERM, signal.SIGINT):
        signal.signal(sig, lambda *_: pool.request_stop())
    pool.wait()
    pool.stop()
    return 0
