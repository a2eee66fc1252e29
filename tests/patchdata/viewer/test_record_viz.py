"""``patchdata record --viz``: refuses plainly, before recording anything, when no viewer can be shown."""

from __future__ import annotations

import pytest

from patchdata.cli import main


def test_viz_without_a_display_refuses_and_suggests_view(capsys, tmp_path, monkeypatch):
    monkeypatch.delenv("DISPLAY", raising=False)
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)
    out = tmp_path / "session"
    assert main(["record", "--episodes", "1", "--camera-size", "48", "--out", str(out), "--viz"]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1, err
    assert "--viz: no display" in err and "patchdata view DIR --save FILE.rrd" in err and "--viz URL" in err
    assert not out.exists()


@pytest.mark.parametrize("url, needle", [("rerun+http://127.0.0.1:1/proxy", "no Rerun viewer answers"), ("localhost:9876", "not a Rerun viewer URL")])
def test_viz_to_an_unreachable_viewer_refuses(capsys, tmp_path, url, needle):
    out = tmp_path / "session"
    assert main(["record", "--episodes", "1", "--out", str(out), "--viz", url]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and needle in err
    assert not out.exists()
