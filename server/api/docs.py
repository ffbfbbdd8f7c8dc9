"""``/docs`` (Swagger UI) and ``/redoc`` (ReDoc), with their scripts and styles served by the daemon itself.

FastAPI's own pages load them from a CDN, which a rig's network or an air-gapped lab cannot reach; here they come
from ``server/api/static`` (vendored from the npm registry; versions and licences in its README.md). Swagger UI's
validator badge would fetch an image from swagger.io: it is off.
"""

from __future__ import annotations

from pathlib import Path

from fastapi import FastAPI
from fastapi.openapi.docs import get_redoc_html, get_swagger_ui_html
from fastapi.responses import HTMLResponse
from fastapi.staticfiles import StaticFiles

from .security import docs_policy

STATIC = Path(__file__).with_name("static")
STATIC_URL = "/static"


def install_docs(app: FastAPI) -> dict[str, str]:
    """The two pages and ``/static`` on ``app`` (made with ``docs_url=None, redoc_url=None``); the
    Content-Security-Policy of each page (``security.docs_policy``: its inline script by its hash).

    Each page is made once: it depends on the app's title, version and OpenAPI URL only, so the hash in the
    policy is the hash of the script every answer carries."""
    openapi_url = app.openapi_url or "/openapi.json"
    title = f"{app.title} {app.version}"
    swagger = get_swagger_ui_html(openapi_url=openapi_url, title=f"{title}: Swagger UI",
                                  swagger_js_url=f"{STATIC_URL}/swagger-ui/swagger-ui-bundle.js",
                                  swagger_css_url=f"{STATIC_URL}/swagger-ui/swagger-ui.css",
                                  swagger_favicon_url=f"{STATIC_URL}/swagger-ui/favicon-32x32.png",
                                  swagger_ui_parameters={"validatorUrl": None}).body
    redoc_page = get_redoc_html(openapi_url=openapi_url, title=f"{title}: ReDoc",
                                redoc_js_url=f"{STATIC_URL}/redoc/redoc.standalone.js",
                                redoc_favicon_url=f"{STATIC_URL}/swagger-ui/favicon-32x32.png",
                                with_google_fonts=False).body

    @app.get("/docs", include_in_schema=False)
    def swagger_ui() -> HTMLResponse:
        return HTMLResponse(swagger)

    @app.get("/redoc", include_in_schema=False)
    def redoc() -> HTMLResponse:
        return HTMLResponse(redoc_page)

    app.mount(STATIC_URL, StaticFiles(directory=STATIC), name="static")
    return {"/docs": docs_policy(bytes(swagger)), "/redoc": docs_policy(bytes(redoc_page))}
