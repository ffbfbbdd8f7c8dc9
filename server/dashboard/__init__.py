"""The dashboard: server-rendered pages at ``/`` over the same store and service reads as ``/v1``.

``pages`` holds the routes (sign-in, students, cohorts, progress grid, student, compare,
the override form), ``charts`` the hand-written SVG they draw, ``templates``
and ``static`` ship in the package (no CDN, nothing fetched at run time). A
page polls ``/v1/activity`` and redraws its live part when the tenant
changed (``static/dashboard.js``). Who is signed in is ``api.auth``'s
business: a page only reads the principal it found (``auth.signed_in``).
"""

from __future__ import annotations

from pathlib import Path

from fastapi import FastAPI
from starlette.staticfiles import StaticFiles

from .pages import router

STATIC = Path(__file__).parent / "static"


def install(app: FastAPI) -> None:
    app.include_router(router)
    app.mount("/dashboard/static", StaticFiles(directory=STATIC), name="dashboard-static")  # /static: /docs' assets
