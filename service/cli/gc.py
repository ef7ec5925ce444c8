"""``frde gc --older-than 30d [--data DIR] [--dry-run]``: delete the data (results, fields) of
the service's jobs that finished longer ago than that, and the leftovers nobody refers to
(``service.retention.gc``). The job rows stay listed, marked as deleted."""

from __future__ import annotations

import argparse


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "gc", help="delete the data of the service's jobs finished longer ago than --older-than"
    )
    p.add_argument(
        "--older-than",
        required=True,
        metavar="AGE",
        help="age of a finished job whose data goes: 30d, 12h, 90m, 45s (d/h/m/s/w)",
    )
    p.add_argument("--data", default=None, help="the service's data dir (default ./frde-data)")
    p.add_argument("--dry-run", action="store_true", help="list what would go; delete nothing")
    p.set_defaults(func=gc)


def _size(n: int) -> str:
    for unit, scale in (("GB", 1e9), ("MB", 1e6), ("kB", 1e3)):
        if n >= scale:
            return f"{n / scale:.1f} {unit}"
    return f"{n} B"


def gc(args: argparse.Namespace) -> int:
    from frde.service import retention
    from frde.service.settings import Settings
    from frde.service.store import Store

    age_s = retention.parse_age(args.older_than)
    settings = Settings.from_env(data=args.data)
    if not settings.db_path.is_file():
        raise FileNotFoundError(f"--data: no frde store at {settings.db_path}")
    store = Store(settings.db_path)
    done = retention.gc(store, settings.data, age_s, dry_run=args.dry_run)
    verb = "would delete" if args.dry_run else "deleted"
    for path in done.paths:
        print(f"{verb} {path}")
    print(
        f"frde gc: {verb} the data of {len(done.jobs)} job(s) finished more than "
        f"{args.older_than} ago and {len(done.paths)} file(s)/folder(s), "
        f"{_size(done.freed_bytes)}"
    )
    return 0
