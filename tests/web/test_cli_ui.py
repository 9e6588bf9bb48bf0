"""``distoxcal ui``: the command, its URL and token, Ctrl-C, and the package's layers."""

from __future__ import annotations

import ast
from pathlib import Path

import httpx
import pytest

import distoxcal
from distoxcal.cli.main import build_parser, main
from distoxcal.errors import OptionError
from distoxcal.web import WorkbenchServer

from ..conftest import Child

PKG = Path(distoxcal.__file__).parent
# generous: on a machine busy with other work, starting Python and the server can take long
PATIENCE = 120.0


class _Ui(Child):
    """``distoxcal ui --no-browser`` on the store ``db``."""

    def __init__(self, db: Path) -> None:
        super().__init__("ui", "--no-browser", env={"DISTOXCAL_DB": str(db)},
                         patience=PATIENCE)

    def line(self) -> str:
        got = self.next_line()
        assert got is not None, f"distoxcal ui printed nothing more; stderr: {''.join(self.err)}"
        return got


def test_ui_prints_a_url_with_a_token_and_serves_the_store(tmp_path: Path) -> None:
    db = tmp_path / "cal.sqlite"
    assert main(["--db", str(db), "instrument", "add", "X310-1", "--family", "X310"]) == 0
    ui = _Ui(db)
    try:
        first = ui.line()
        assert str(db) in first
        url = ui.line().split()[-1]
        assert url.startswith("http://127.0.0.1:") and "/?token=" in url
        base, token = url.split("/?token=")
        assert httpx.get(base + "/api/instruments", timeout=PATIENCE).status_code == 403
        r = httpx.get(base + "/api/instruments", headers={"X-Distoxcal-Token": token},
                      timeout=PATIENCE)
        assert [i["name"] for i in r.json()["instruments"]] == ["X310-1"]
    finally:
        code = ui.stop()
    assert code == 0, "".join(ui.err)
    with pytest.raises(httpx.TransportError):
        httpx.get(base + "/api/instruments", headers={"X-Distoxcal-Token": token}, timeout=5)


def test_ctrl_c_stops_the_ui_while_a_request_is_in_hand(tmp_path: Path) -> None:
    # An event stream never ends by itself: Ctrl-C must stop the server all the same.
    ui = _Ui(tmp_path / "cal.sqlite")
    try:
        ui.line()
        base, token = ui.line().split()[-1].split("/?token=")
        with httpx.stream("GET", base + "/api/device/events",
                          headers={"X-Distoxcal-Token": token}, timeout=PATIENCE) as stream:
            assert stream.status_code == 200
            code = ui.stop()
    finally:
        code = ui.stop()
    assert code == 0, "".join(ui.err)


def test_ctrl_c_as_soon_as_it_has_printed_stops_it(tmp_path: Path) -> None:
    ui = _Ui(tmp_path / "cal.sqlite")
    try:
        ui.line()  # the server is up, the URL and the browser are next
    finally:
        code = ui.stop()
    assert code == 0, "".join(ui.err)


def test_the_workbench_socket_is_tcp_so_responses_go_out_at_once(tmp_path: Path) -> None:
    # asyncio sets TCP_NODELAY only on sockets whose protocol reads IPPROTO_TCP; one made with
    # protocol 0 left Nagle's algorithm on, and each response waited some 40 ms for an ACK
    # (about 50 ms a request on this machine, 9 ms now).
    import socket

    with WorkbenchServer(tmp_path / "s.sqlite") as server:
        assert server._sock.proto == socket.IPPROTO_TCP


def test_ui_options() -> None:
    args = build_parser().parse_args(["ui", "--port", "8123", "--no-browser"])
    assert (args.port, args.browser) == (8123, False)
    for bad in ("0", "70000", "x"):
        with pytest.raises(SystemExit) as e:
            build_parser().parse_args(["ui", "--port", bad])
        assert e.value.code == 2
    with pytest.raises(OptionError):
        WorkbenchServer(port=-1)


def test_a_port_in_use_is_refused(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    with WorkbenchServer(tmp_path / "a.sqlite") as busy:
        assert main(["--db", str(tmp_path / "b.sqlite"), "ui", "--no-browser", "--port",
                     str(busy.port)]) == 1
    assert "cannot listen" in capsys.readouterr().err


def _imports(path: Path) -> set[str]:
    out = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.Import):
            out |= {a.name for a in node.names}
        elif isinstance(node, ast.ImportFrom) and node.module:
            out.add(node.module)
    return out


@pytest.mark.parametrize("layer", ["io", "store", "device"])
def test_no_layer_below_imports_the_workbench(layer: str) -> None:
    files = sorted((PKG / layer).rglob("*.py"))
    assert files
    for f in files:
        bad = [m for m in _imports(f) if m.startswith("distoxcal.web")]
        assert not bad, f"{f} imports {bad}"


def test_the_workbench_does_not_import_the_command_line() -> None:
    for f in sorted((PKG / "web").glob("*.py")):
        bad = [m for m in _imports(f) if m.startswith("distoxcal.cli")]
        assert not bad, f"{f} imports {bad}"


def test_no_module_of_the_workbench_looks_for_parts_by_name() -> None:
    # the scaffolding that answered "not in this build" is gone: plain imports only
    for f in sorted((PKG / "web").rglob("*.py")):
        text = f.read_text()
        assert "import_module" not in text and "__import__" not in text, f
        assert "not in this build" not in text, f
    for f in sorted((PKG / "web" / "static").glob("*.js")):
        text = f.read_text()
        assert "not in this build" not in text and "import(" not in text, f
