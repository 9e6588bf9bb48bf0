"""The workbench's application: the JSON API, the pages, Plotly.js, behind the token guard."""

from __future__ import annotations

import os
from collections.abc import AsyncIterator
from contextlib import asynccontextmanager
from importlib import resources
from pathlib import Path
from typing import Any

from fastapi import FastAPI
from fastapi.openapi.utils import get_openapi
from fastapi.responses import FileResponse, Response
from fastapi.staticfiles import StaticFiles

from distoxcal import __version__
from distoxcal.web import (
    errors,
    routes_check,
    routes_device,
    routes_history,
    routes_results,
    routes_store,
)
from distoxcal.web.limits import BodyLimit
from distoxcal.web.security import HEADER, TokenGuard, new_token
from distoxcal.web.state import Workbench
from distoxcal.workflow import Settings

__all__ = ["STATIC", "create_app", "plotly_js"]

STATIC = Path(__file__).parent / "static"
"""The pages' files."""

DESCRIPTION = """The JSON API of the distoxcal workbench: the pages are built on it.

Every request needs the token that `distoxcal ui` prints, in the `X-Distoxcal-Token` header, as
`Authorization: Bearer TOKEN`, or as `?token=` (never a cookie: cookies do not know ports); and
a `Host` header of `localhost` or `127.0.0.1`. Bad input is refused with 422 and the field named in
`detail[].loc`; nothing is stored then. A request body is at most 1 MB, a file upload at most
20 MB (413 beyond).
"""


def plotly_js() -> Path:
    """The ``plotly.min.js`` bundled with the installed ``plotly`` package."""
    return Path(str(resources.files("plotly") / "package_data" / "plotly.min.js"))


def create_app(db: str | os.PathLike[str] | None = None, *, token: str | None = None,
               device_settings: Settings | None = None) -> FastAPI:
    """The workbench as an ASGI application over the store ``db``.

    Parameters
    ----------
    db : path-like, optional
        The database (default ``$DISTOXCAL_DB``, else the user's data folder).
    token : str, optional
        The token requests must carry (default: a fresh random one; ``app.state.token``).
    device_settings : Settings, optional
        Time-outs and retries for the instrument.

    Returns
    -------
    FastAPI
        The application, behind :class:`~distoxcal.web.security.TokenGuard`.

    """
    token = token or new_token()
    wb = Workbench(db, token, device_settings=device_settings)

    @asynccontextmanager
    async def lifespan(_: FastAPI) -> AsyncIterator[None]:
        yield
        wb.close()

    app = FastAPI(title="distoxcal workbench", version=__version__, description=DESCRIPTION,
                  docs_url=None, redoc_url=None, lifespan=lifespan)
    app.state.workbench = wb
    app.state.token = token
    errors.install(app)
    app.include_router(routes_store.router)
    app.include_router(routes_results.router)
    app.include_router(routes_device.router)
    app.include_router(routes_check.router)
    app.include_router(routes_history.router)

    @app.get("/api/version", tags=["workbench"], summary="The version and the database")
    def version() -> dict[str, Any]:
        """The version of distoxcal, and the database the workbench uses."""
        return {"version": __version__, "db": wb.db_path}

    @app.get("/api/families", tags=["workbench"], summary="The instrument families")
    def families() -> dict[str, Any]:
        """Every instrument family distoxcal knows: its key (what the API takes), its name, the
        other names files use for it, how it talks, its sensor sets, and whether it takes
        non-linear terms (from which firmware)."""
        from distoxcal.instruments import FAMILIES

        return {"families": [
            {"key": f.key, "title": f.title, "aliases": list(f.aliases), "link": f.link,
             "sensor_sets": f.sensor_sets, "linear_only": f.linear_only,
             "nonlinear_since": None if f.nonlinear_since is None else str(f.nonlinear_since)}
            for f in FAMILIES.values()]}

    @app.get("/api/policies", tags=["workbench"], summary="The grouping policies")
    def policies() -> dict[str, Any]:
        """Every grouping policy (:mod:`distoxcal.grouping`'s one list): its name (what the API
        takes as ``groups`` or ``policy``), its words, and its default tolerance in degrees
        (null: it takes none). ``file`` keeps the stored groups."""
        from distoxcal.grouping import policies

        return {"policies": policies()}

    @app.get("/", include_in_schema=False)
    def index() -> FileResponse:
        return FileResponse(STATIC / "index.html", headers={"Cache-Control": "no-store"})

    @app.get("/favicon.ico", include_in_schema=False)
    def favicon() -> FileResponse:
        # browsers ask for /favicon.ico whatever the page says: a 404 there is a console error
        return FileResponse(STATIC / "favicon.svg", media_type="image/svg+xml",
                            headers={"Cache-Control": "max-age=86400"})

    @app.get("/static/plotly.min.js", include_in_schema=False)
    def plotly() -> Response:
        return FileResponse(plotly_js(), media_type="text/javascript",
                            headers={"Cache-Control": "max-age=86400"})

    app.mount("/static", StaticFiles(directory=STATIC), name="static")

    def openapi() -> dict[str, Any]:
        if app.openapi_schema is None:
            schema = get_openapi(title=app.title, version=app.version,
                                 description=app.description, routes=app.routes)
            schema.setdefault("components", {})["securitySchemes"] = {
                "token": {"type": "apiKey", "in": "header", "name": HEADER}}
            schema["security"] = [{"token": []}]
            app.openapi_schema = schema
        return app.openapi_schema

    app.openapi = openapi  # type: ignore[method-assign]
    app.add_middleware(BodyLimit)  # inside the guard: a body is counted once the token is good
    app.add_middleware(TokenGuard, token=token)
    return app
