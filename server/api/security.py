"""``SecurityHeaders``: the headers every answer carries, added in one place of the one middleware stack.

* ``Content-Security-Policy``: scripts, styles, images and requests from the daemon itself only (the dashboard's
  files, ``/dashboard/static``; nothing inline, so a script that got into a page anyway does not run), no
  plugins, no ``<base>``, forms only to this origin, never framed (``frame-ancestors 'none'``). The docs pages
  (``/docs``, ``/redoc``) get the one policy that lets them run, ``docs_policy``: their inline start-up script by
  its hash, and inline styles (Swagger UI and ReDoc set styles from their scripts); they show the daemon's own
  OpenAPI document, nothing a person wrote.
* ``X-Frame-Options: DENY`` (what ``frame-ancestors`` says, for browsers that predate it),
  ``X-Content-Type-Options: nosniff``, and ``Referrer-Policy: same-origin``: no URL of this site (a student's
  id in it) goes to another site, while a form sent to this origin still carries its ``Origin`` (which
  ``no-referrer`` would turn into ``null``).

Added to the answer's headers as they pass, precomputed: no copy of the body, a few list items per answer.
"""

from __future__ import annotations

import base64
import hashlib
import re

from starlette.types import ASGIApp, Message, Receive, Scope, Send

_COMMON = "default-src 'self'; object-src 'none'; base-uri 'none'; form-action 'self'; frame-ancestors 'none'"
POLICY = f"{_COMMON}; script-src 'self'; style-src 'self'; img-src 'self' data:; connect-src 'self'"
_INLINE_SCRIPT = re.compile(rb"<script>(.*?)</script>", re.S)


def docs_policy(*pages: bytes) -> str:
    """The policy of the docs pages: that of every page, plus the hashes of the inline scripts of ``pages``, inline
    styles, and workers from ``blob:`` (ReDoc's search)."""
    hashes = "".join(f" 'sha256-{base64.b64encode(hashlib.sha256(script).digest()).decode()}'"
                     for page in pages for script in _INLINE_SCRIPT.findall(page))
    return (f"{_COMMON}; script-src 'self'{hashes}; style-src 'self' 'unsafe-inline'; img-src 'self' data:; "
            "connect-src 'self'; worker-src 'self' blob:")


def _headers(policy: str) -> list[tuple[bytes, bytes]]:
    return [(b"content-security-policy", policy.encode()), (b"x-frame-options", b"DENY"),
            (b"x-content-type-options", b"nosniff"), (b"referrer-policy", b"same-origin")]


class SecurityHeaders:
    """ASGI: the headers above on every HTTP answer; ``policies``: another policy for these exact paths."""

    def __init__(self, app: ASGIApp, policies: dict[str, str] | None = None):
        self.app = app
        self._default = _headers(POLICY)
        self._by_path = {path: _headers(policy) for path, policy in (policies or {}).items()}

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        if scope["type"] != "http":
            return await self.app(scope, receive, send)
        extra = self._by_path.get(scope["path"], self._default)

        async def send_with_headers(message: Message) -> None:
            if message["type"] == "http.response.start":
                message["headers"] = [*message.get("headers", ()), *extra]
            await send(message)

        await self.app(scope, receive, send_with_headers)
