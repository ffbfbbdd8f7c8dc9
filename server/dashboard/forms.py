"""The dashboard's forms: each carries a CSRF token and must come from this very origin.

* **The token.** A signed-in page's token is its session's (``api.sessions.csrf_token``: an HMAC of the session
  token), so no value the sender chose is ever taken, whatever cookie it planted. Before a sign-in (the sign-in
  form itself) and in ``--dev`` there is no session: the token is a random one, double-submitted in a cookie
  of its own (``CSRF_COOKIE``).
* **The origin.** A form whose ``Origin`` header names another origin is refused: scheme, host and port must all
  be this one's. The scheme is the browser's, which the app learns from the proxy's ``X-Forwarded-Proto`` (as
  for the cookie's ``Secure``: docs/deploy.md); a default port may be written or left out.
"""

from __future__ import annotations

import secrets
from urllib.parse import parse_qs, urlsplit

from fastapi import Request

from ..api.auth import session_cookie, signed_in
from ..api.sessions import csrf_token

CSRF_COOKIE = "teachd_csrf"
MAX_FORM_BYTES = 16_384
_PORTS = {"http": 80, "https": 443}


class Refused(Exception):
    def __init__(self, status: int, message: str):
        super().__init__(message)
        self.status, self.message = status, message


def session_token(request: Request) -> str | None:
    """The CSRF token of this request's session; None when it has none (not signed in, or ``--dev``)."""
    if request.app.state.auth.dev or signed_in(request.scope) is None:
        return None
    token = session_cookie(request.scope)
    return None if token is None else csrf_token(token)


def _origin(scheme: str, netloc: str) -> tuple[str, str, int] | None:
    """(scheme, host, port) of an http(s) origin, lower case, the port filled in; None for anything else."""
    try:
        parts = urlsplit(f"{scheme}://{netloc}")
        port = parts.port
    except ValueError:
        return None
    scheme = parts.scheme.lower()
    if scheme not in _PORTS or not parts.hostname or parts.username is not None or parts.password is not None:
        return None
    return scheme, parts.hostname.lower(), port or _PORTS[scheme]


def same_origin(request: Request, origin: str) -> bool:
    """Whether ``origin`` (an ``Origin`` header) is this request's own origin: scheme, host and port."""
    scheme, separator, netloc = origin.partition("://")
    if not separator or "/" in netloc or "?" in netloc or "#" in netloc:
        return False  # "null", a path: not an origin of this site
    sent = _origin(scheme, netloc)
    return sent is not None and sent == _origin(request.url.scheme, request.headers.get("host", ""))


async def read_form(request: Request) -> dict[str, str]:
    """An urlencoded form of this origin with its CSRF token; ``Refused`` otherwise."""
    origin = request.headers.get("origin")
    if origin is not None and not same_origin(request, origin):
        raise Refused(403, f"a form from another origin ({origin[:200]}) is refused")
    body = await request.body()
    if len(body) > MAX_FORM_BYTES:
        raise Refused(413, "the form is too large")
    form = {k: v[0] for k, v in parse_qs(body.decode("utf-8", "replace"), keep_blank_values=True).items()}
    expected = session_token(request) or request.cookies.get(CSRF_COOKIE)
    if not expected or not secrets.compare_digest(form.get("csrf", "").encode(), expected.encode()):
        raise Refused(403, "the form's CSRF token is missing or stale: reload the page and send it again")
    return form
