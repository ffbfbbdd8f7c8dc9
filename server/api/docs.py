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

STATIC = Path(__file__).with_name("static")
STATIC_URL = "/static"


def install_docs(app: FastAPI) -> None:
    """The two pages and ``/static`` on ``app`` (made with ``docs_url=None, redoc_url=None``)."""
    openapi_url = app.openapi_url or "/openapi.json"
    title = f"{app.title} {app.version}"

    @app.get("/docs", include_in_schema=False)
    def swagger_ui() -> HTMLResponse:
        return get_swagger_ui_html(openapi_url=openapi_url, title=f"{title}: Swagger UI",
                                   swagger_js_url=f"{STATIC_URL}/swagger-ui/swagger-ui-bundle.js",
                                   swagger_css_url=f"{STATIC_URL}/swagger-ui/swagger-ui.css",
                                   swagger_favicon_url=f"{STATIC_URL}/swagger-ui/favicon-32x32.png",
                                   swagger_ui_parameters={"validatorUrl": None})

    @app.get("/redoc", include_in_schema=False)
    def redoc() -> HTMLResponse:
        return get_redoc_html(openapi_url=openapi_url, title=f"{title}: ReDoc",
                              redoc_js_url=f"{STATIC_URL}/redoc/redoc.standalone.js",
                              redoc_favicon_url=f"{STATIC_URL}/swagger-ui/favicon-32x32.png", with_google_fonts=False)

    app.mount(STATIC_URL, StaticFiles(directory=STATIC), name="static")
