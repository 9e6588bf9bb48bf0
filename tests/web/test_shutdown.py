"""The workbench answers while a long request computes, and stops without waiting for it (issue
21, 6: a survey check of 12,000 legs froze every request and SIGTERM; origin:
../shared/data/repro/r3-web-survey-freeze.sh). The times are measured by
benches/web_responsive.py; here only the order of events is checked. The request left unfinished
is answered 503, "stopping" (it was a 500, with a traceback in the caver's terminal)."""

from __future__ import annotations

import threading
from pathlib import Path
from typing import Any

import httpx
import pytest

from distoxcal.web import WorkbenchServer, quality

from .conftest import FAST


def test_the_server_stops_while_a_request_still_computes(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    started, done, release = threading.Event(), threading.Event(), threading.Event()

    def long_check(*_: Any, **__: Any) -> dict[str, Any]:
        started.set()
        release.wait(8)  # a long computation that lets other threads run, as the engine does
        done.set()
        return {}

    monkeypatch.setattr(quality, "check_survey_file", long_check)
    server = WorkbenchServer(tmp_path / "store.sqlite", device_settings=FAST).start()
    head = {"X-Distoxcal-Token": server.token}
    answers: list[Any] = []

    def send() -> None:
        try:
            answers.append(httpx.post(server.base + "/api/checks/survey", headers=head,
                                      files={"file": ("s.csv", b"from,to\n")}, timeout=60))
        except httpx.HTTPError as e:  # the server went away: that is the point
            answers.append(e)

    thread = threading.Thread(target=send, daemon=True)
    thread.start()
    try:
        assert started.wait(30)
        # meanwhile the workbench answers
        assert httpx.get(server.base + "/api/version", headers=head).status_code == 200
        assert server.stop() and not server.running
        assert not done.is_set(), "the server waited for the computation to end"
        thread.join(30)
        assert isinstance(answers[0], httpx.Response), answers
        assert answers[0].status_code == 503 and "stopping" in answers[0].json()["detail"]
    finally:
        release.set()
        thread.join(30)
        server.stop()
