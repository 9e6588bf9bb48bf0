"""Only the holder of the token, on this machine, may drive the workbench."""

from __future__ import annotations

import httpx
import pytest

from distoxcal.web import WorkbenchServer
from distoxcal.web.security import host_allowed, public

from .conftest import dump

OLD_COOKIE = "distoxcal_token"  # the cookie the workbench set until issue 21, 7


def test_listens_on_loopback_only(server: WorkbenchServer) -> None:
    assert server.base.startswith("http://127.0.0.1:")
    assert server._sock.getsockname()[0] == "127.0.0.1"
    assert "?token=" in server.url and len(server.token) >= 32


@pytest.mark.parametrize("path", ["/api/instruments", "/openapi.json", "/api/device",
                                  "/api/version", "/api/calibrations/1/report"])
def test_without_the_token_the_api_is_refused(server: WorkbenchServer, path: str) -> None:
    r = httpx.get(server.base + path)
    assert r.status_code == 403
    assert "token" in r.text
    wrong = httpx.get(server.base + path, headers={"X-Distoxcal-Token": "0" * 48})
    assert wrong.status_code == 403


def test_the_pages_code_is_served_without_the_token_and_holds_no_data(
        server: WorkbenchServer) -> None:
    # a page reloaded without the token in its address reads it back from its own storage
    for path in ("/", "/static/app.js", "/static/api.js", "/static/plotly.min.js"):
        r = httpx.get(server.base + path)
        assert r.status_code == 200, path
        assert server.token not in r.text and server.db_path not in r.text
        assert "set-cookie" not in r.headers


def test_the_public_pages_lead_nowhere_else(server: WorkbenchServer) -> None:
    import socket

    for raw in ("/static/../api/instruments", "/static/..%2fapi/instruments",
                "/static/%2e%2e/api/instruments", "/static//../../openapi.json",
                "/static/../../../etc/passwd"):
        with socket.create_connection(("127.0.0.1", server.port), timeout=10) as sock:
            sock.sendall(f"GET {raw} HTTP/1.1\r\nHost: 127.0.0.1\r\nConnection: close\r\n\r\n"
                         .encode())
            got = b""
            while chunk := sock.recv(65536):
                got += chunk
        status = int(got.split(b" ", 2)[1])
        assert status in (403, 404), (raw, got[:300])
        assert b"instruments" not in got.split(b"\r\n\r\n", 1)[1] and b"root:" not in got


def test_public() -> None:
    assert public("GET", "/") and public("HEAD", "/static/style.css")
    assert not public("POST", "/static/app.js") and not public("GET", "/api/version")
    assert not public("GET", "/openapi.json") and not public("GET", "/staticx")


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


def test_the_token_by_header_bearer_and_query_never_a_cookie(server: WorkbenchServer) -> None:
    url = server.base + "/api/instruments"
    assert httpx.get(url, headers={"X-Distoxcal-Token": server.token}).status_code == 200
    assert httpx.get(url, headers={"Authorization": f"Bearer {server.token}"}).status_code == 200
    assert httpx.get(url, params={"token": server.token}).status_code == 200
    # a cookie is sent to every server on 127.0.0.1, whatever its port: it is no credential
    assert httpx.get(url, cookies={OLD_COOKIE: server.token}).status_code == 403


def test_the_printed_url_serves_the_page_and_sets_no_cookie(server: WorkbenchServer) -> None:
    r = httpx.get(server.url, follow_redirects=False)
    assert r.status_code == 200 and "<main" in r.text
    assert "set-cookie" not in r.headers
    assert r.headers["referrer-policy"] == "no-referrer"  # the address holds the token
    assert r.headers["cache-control"] == "no-store"
    wrong = httpx.get(f"{server.base}/?token={'1' * 48}")
    assert wrong.status_code == 403 and "not the token" in wrong.text


def test_no_answer_may_be_framed_by_another_page(server: WorkbenchServer) -> None:
    # framed by a page of another port, the workbench would run with the token it keeps
    for path in ("/", "/static/app.js", "/api/version"):
        for headers in ({"X-Distoxcal-Token": server.token}, {}):
            r = httpx.get(server.base + path, headers=headers)
            assert r.headers["x-frame-options"] == "DENY", (path, r.status_code)
            assert "frame-ancestors 'none'" in r.headers["content-security-policy"]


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
    if cookie:  # as a browser that still holds the cookie of an older workbench sends it
        return httpx.post(server.base + "/api/instruments", json={"name": name},
                          headers=headers, cookies={OLD_COOKIE: server.token})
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
    r = _post_instrument(server, f"http://{host}:{server.port}", f"mine-{host}")
    assert r.status_code == 201, r.text


def test_scripts_with_the_token_and_no_origin_may_write(server: WorkbenchServer) -> None:
    assert _post_instrument(server, None, "script").status_code == 201


def test_a_multipart_import_from_another_port_is_refused(server: WorkbenchServer) -> None:
    # a form post needs no preflight: the Origin check alone keeps it out
    from .conftest import ONE_SET

    before = dump(server.db_path)
    r = httpx.post(server.base + "/api/import",
                   headers={"Origin": "http://127.0.0.1:9999", "X-Distoxcal-Token": server.token},
                   files={"file": ("a.csv", ONE_SET.read_bytes())}, data={"instrument": "X"})
    assert r.status_code == 403
    assert dump(server.db_path) == before


def test_the_printed_url_redirects_nowhere(server: WorkbenchServer) -> None:
    # the token is taken from the address by the page itself: no redirect that could lead away
    with httpx.Client(base_url=server.base) as c:
        for path in ("//evil.example/x", "///evil.example/x", "/\\evil.example/x",
                     "//evil.example", "/%2F%2Fevil.example/x", "/"):
            r = c.get(f"{path}?token={server.token}", follow_redirects=False)
            assert not 300 <= r.status_code < 400 and "location" not in r.headers, path
