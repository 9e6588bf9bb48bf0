"""Only the holder of the token, on this machine, may drive the workbench."""

from __future__ import annotations

import httpx
import pytest

from distoxcal.web import WorkbenchServer
from distoxcal.web.security import COOKIE, host_allowed

from .conftest import dump


def test_listens_on_loopback_only(server: WorkbenchServer) -> None:
    assert server.base.startswith("http://127.0.0.1:")
    assert server._sock.getsockname()[0] == "127.0.0.1"
    assert "?token=" in server.url and len(server.token) >= 32


@pytest.mark.parametrize("path", ["/", "/api/instruments", "/openapi.json", "/static/app.js",
                                  "/static/plotly.min.js", "/api/device"])
def test_without_the_token_everything_is_refused(server: WorkbenchServer, path: str) -> None:
    r = httpx.get(server.base + path)
    assert r.status_code == 403
    assert "token" in r.text
    wrong = httpx.get(server.base + path, headers={"X-Distoxcal-Token": "0" * 48})
    assert wrong.status_code == 403


@pytest.mark.parametrize("host", ["evil.example", "evil.example:8000", "127.0.0.1.evil.example",
                                  "localhost.evil.example", "192.168.1.5", "[::1]", "",
                                  "localhost@evil.example", "127.0.0.1:notaport"])
def test_a_foreign_host_is_refused_even_with_the_token(server: WorkbenchServer,
                                                       host: str) -> None:
    r = httpx.get(server.base + "/api/instruments",
                  headers={"X-Distoxcal-Token": server.token, "Host": host})
    assert r.status_code == 403
    assert "Host" in r.json()["detail"]


@pytest.mark.parametrize("host", ["localhost", "127.0.0.1", "LOCALHOST"])
def test_local_hosts_with_the_token_pass(server: WorkbenchServer, host: str) -> None:
    r = httpx.get(server.base + "/api/instruments",
                  headers={"X-Distoxcal-Token": server.token, "Host": f"{host}:{server.port}"})
    assert r.status_code == 200
    assert r.json() == {"instruments": []}


def test_the_token_by_header_bearer_cookie_and_query(server: WorkbenchServer) -> None:
    url = server.base + "/api/instruments"
    assert httpx.get(url, headers={"Authorization": f"Bearer {server.token}"}).status_code == 200
    assert httpx.get(url, cookies={COOKIE: server.token}).status_code == 200
    assert httpx.get(url, params={"token": server.token}).status_code == 200


def test_the_printed_url_sets_the_cookie_and_drops_the_token(server: WorkbenchServer) -> None:
    r = httpx.get(server.url, follow_redirects=False)
    assert r.status_code == 303
    assert r.headers["location"] == "/"
    cookie = r.headers["set-cookie"]
    assert f"{COOKIE}={server.token}" in cookie
    assert "HttpOnly" in cookie and "SameSite=Strict" in cookie
    with httpx.Client(base_url=server.base, follow_redirects=True) as c:
        assert c.get(server.url.replace(server.base, "")).status_code == 200  # redirect, cookie
        assert c.get("/api/instruments").status_code == 200


def test_a_request_from_another_site_changes_nothing(server: WorkbenchServer) -> None:
    before = dump(server.db_path)
    for headers in ({}, {"X-Distoxcal-Token": "x" * 48},
                    {"X-Distoxcal-Token": server.token, "Origin": "http://evil.example"},
                    {"X-Distoxcal-Token": server.token, "Host": "evil.example"}):
        r = httpx.post(server.base + "/api/instruments", json={"name": "sneaky"},
                       headers=headers)
        assert r.status_code == 403, headers
    assert dump(server.db_path) == before
    ok = httpx.post(server.base + "/api/instruments", json={"name": "mine"},
                    headers={"X-Distoxcal-Token": server.token,
                             "Origin": f"http://localhost:{server.port}"})
    assert ok.status_code == 201


def test_host_allowed() -> None:
    assert host_allowed("localhost:1") and host_allowed("127.0.0.1")
    assert not host_allowed(None) and not host_allowed("127.0.0.2")


def _post_instrument(server: WorkbenchServer, origin: str | None, name: str,
                     cookie: bool = False) -> httpx.Response:
    headers = {} if origin is None else {"Origin": origin}
    if cookie:
        return httpx.post(server.base + "/api/instruments", json={"name": name},
                          headers=headers, cookies={COOKIE: server.token})
    headers["X-Distoxcal-Token"] = server.token
    return httpx.post(server.base + "/api/instruments", json={"name": name}, headers=headers)


@pytest.mark.parametrize("origin", ["http://127.0.0.1:9999", "http://localhost:9999",
                                    "http://127.0.0.1", "null", "https://127.0.0.1:{port}",
                                    "http://evil.example:{port}", "http://[::1]:{port}",
                                    "http://127.0.0.1:{port}.evil.example", "file://",
                                    "http://user@127.0.0.1:{port}", ""])
def test_only_the_workbench_s_own_origin_may_write(server: WorkbenchServer, origin: str) -> None:
    # a page served on another local port is another site: with the cookie, or the header
    before = dump(server.db_path)
    origin = origin.format(port=server.port)
    for cookie in (True, False):
        r = _post_instrument(server, origin, "sneaky", cookie=cookie)
        assert r.status_code == 403, (origin, cookie, r.text)
        assert "another site" in r.json()["detail"]
    assert dump(server.db_path) == before


@pytest.mark.parametrize("host", ["127.0.0.1", "localhost", "LOCALHOST"])
def test_the_workbench_s_own_origins_may_write(server: WorkbenchServer, host: str) -> None:
    r = _post_instrument(server, f"http://{host}:{server.port}", f"mine-{host}", cookie=True)
    assert r.status_code == 201, r.text


def test_scripts_with_the_token_and_no_origin_may_write(server: WorkbenchServer) -> None:
    assert _post_instrument(server, None, "script").status_code == 201


def test_a_multipart_import_from_another_port_is_refused(server: WorkbenchServer) -> None:
    # a form post needs no preflight: the Origin check alone keeps it out
    from .conftest import ONE_SET

    before = dump(server.db_path)
    r = httpx.post(server.base + "/api/import", cookies={COOKIE: server.token},
                   headers={"Origin": "http://127.0.0.1:9999"},
                   files={"file": ("a.csv", ONE_SET.read_bytes())}, data={"instrument": "X"})
    assert r.status_code == 403
    assert dump(server.db_path) == before


@pytest.mark.parametrize("path", ["//evil.example/x", "///evil.example/x", "/\\evil.example/x",
                                  "//evil.example", "/%2F%2Fevil.example/x"])
def test_the_redirect_that_drops_the_token_stays_on_the_workbench(server: WorkbenchServer,
                                                                  path: str) -> None:
    with httpx.Client(base_url=server.base) as c:
        r = c.get(f"{path}?token={server.token}", follow_redirects=False)
    assert r.status_code == 303
    location = r.headers["location"]
    assert location.startswith("/") and not location.startswith("//")
    assert not location.startswith("/\\")
    # a browser resolves it against the workbench, and stays there
    from urllib.parse import urljoin, urlsplit

    assert urlsplit(urljoin(server.base + "/", location)).netloc == f"127.0.0.1:{server.port}"
