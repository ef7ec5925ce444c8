"""Pure ASGI middleware: the bearer token and the request-body size limit.

Both answer before any route runs, with problem+json, so they cover every route including
``/docs`` and ``/openapi.json`` (only ``/healthz`` is open without the token).
"""

from __future__ import annotations

import hmac

from service.api.problems import problem_response

OPEN_PATHS = frozenset({"/healthz", "/v1/healthz"})


class BearerAuth:
    def __init__(self, app, token: str | None):
        self.app = app
        self.expected = f"Bearer {token}".encode() if token else None

    async def __call__(self, scope, receive, send):
        if self.expected is None or scope["type"] != "http" or scope["path"] in OPEN_PATHS:
            return await self.app(scope, receive, send)
        given = dict(scope["headers"]).get(b"authorization", b"")
        if hmac.compare_digest(given, self.expected):
            return await self.app(scope, receive, send)
        response = problem_response(
            401,
            instance=scope["path"],
            detail="this server requires 'Authorization: Bearer <token>'",
            headers={"WWW-Authenticate": 'Bearer realm="frde"'},
        )
        await response(scope, receive, send)


class BodyLimit:
    """Read at most ``limit`` bytes of a body (by Content-Length or while streaming), else 413;
    ``per_path`` gives other limits to some paths (e.g. mesh uploads)."""

    def __init__(self, app, limit: int, per_path: dict[str, int] | None = None):
        self.app = app
        self.default = limit
        self.per_path = per_path or {}

    async def __call__(self, scope, receive, send):
        if scope["type"] != "http":
            return await self.app(scope, receive, send)
        limit = self.per_path.get(scope["path"].rstrip("/"), self.default)
        headers = dict(scope["headers"])
        length = headers.get(b"content-length")
        if length is not None and (not length.isdigit() or int(length) > limit):
            return await self._reject(scope, receive, send, limit)
        if scope["method"] in ("GET", "HEAD", "DELETE", "OPTIONS") and length is None:
            return await self.app(scope, receive, send)
        body, more = b"", True
        while more:
            message = await receive()
            if message["type"] == "http.disconnect":
                return
            body += message.get("body", b"")
            more = message.get("more_body", False)
            if len(body) > limit:
                return await self._reject(scope, receive, send, limit)
        replayed = False

        async def replay():
            nonlocal replayed
            if not replayed:
                replayed = True
                return {"type": "http.request", "body": body, "more_body": False}
            return await receive()

        await self.app(scope, replay, send)

    async def _reject(self, scope, receive, send, limit: int):
        response = problem_response(
            413,
            instance=scope["path"],
            detail=f"the request body is larger than this server's limit of {limit} bytes",
        )
        await response(scope, receive, send)
