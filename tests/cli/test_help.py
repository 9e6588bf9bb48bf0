"""Help that keeps up with the code: what it lists comes from the tables the code reads."""

from __future__ import annotations

import pytest

from distoxcal.cli.main import main
from distoxcal.io import FORMATS


def test_calibrate_s_help_names_every_format_it_reads(capsys: pytest.CaptureFixture[str]) -> None:
    # issue 26, 12: it listed two formats (simple CSV, TopoDroid CSV) where eight are read
    with pytest.raises(SystemExit):
        main(["calibrate", "--help"])
    out = " ".join(capsys.readouterr().out.split())
    file_help = out[out.index("FILE "):out.index("options:")]
    for name in FORMATS:
        assert name in file_help, (name, file_help)
    assert "import-topodroid" in file_help
