"""`patchdata train` and `patchdata models`: bad input is one line and exit 2, nothing is
overwritten; a good run writes a bundle that `models info` describes."""

from __future__ import annotations

import json
import shutil

import pytest

from patchdata.cli import main


def one_line_error(capsys, argv: list[str]) -> str:
    assert main(argv) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1, err
    return err


def test_no_session(capsys, tmp_path):
    err = one_line_error(capsys, ["train", "failure-map", "--out", str(tmp_path / "m")])
    assert "no session given" in err and not (tmp_path / "m").exists()


def test_missing_session(capsys, tmp_path):
    err = one_line_error(capsys, ["train", "failure-map", "--session", str(tmp_path / "nowhere"), "--out", str(tmp_path / "m")])
    assert "does not exist" in err and "patchdata record" in err


def test_not_a_session(capsys, tmp_path):
    (tmp_path / "empty").mkdir()
    err = one_line_error(capsys, ["train", "skill", "--session", str(tmp_path / "empty"), "--out", str(tmp_path / "m")])
    assert "neither a manifest nor episode files" in err


def test_existing_out_is_never_overwritten(capsys, tmp_path):
    out = tmp_path / "models" / "m"
    out.mkdir(parents=True)
    (out / "keep.txt").write_text("mine")
    err = one_line_error(capsys, ["train", "initiation", "--session", str(tmp_path), "--out", str(out)])
    assert "exists already" in err
    assert [p.name for p in out.iterdir()] == ["keep.txt"] and (out / "keep.txt").read_text() == "mine"


def test_models_info_refuses_what_is_not_a_bundle(capsys, tmp_path):
    err = one_line_error(capsys, ["models", "info", str(tmp_path)])
    assert "not a model bundle" in err


def test_models_info_refuses_an_unknown_bundle_schema(capsys, tmp_path):
    (tmp_path / "config.json").write_text(json.dumps({"bundle_schema": "9.0", "model_type": "skill"}))
    err = one_line_error(capsys, ["models", "info", str(tmp_path)])
    assert "bundle schema '9.0'" in err and "reads 1.x" in err


@pytest.mark.slow
def test_full_demo_model_from_a_patch_session(capsys, patch_session, tmp_path):
    err = one_line_error(capsys, ["train", "dmp", "--session", str(patch_session), "--out", str(tmp_path / "m")])
    assert "needs a full-demo session" in err and "--mode full-demo" in err
    err = one_line_error(capsys, ["train", "imitation", "--session", str(patch_session), "--out", str(tmp_path / "m")])
    assert "needs a full-demo session" in err
    assert not (tmp_path / "m").exists()


@pytest.mark.slow
def test_skill_from_a_full_demo_session(capsys, full_session, tmp_path):
    err = one_line_error(capsys, ["train", "skill", "--session", str(full_session), "--out", str(tmp_path / "m")])
    assert "needs a patch session" in err


@pytest.mark.slow
def test_skill_from_a_session_without_demonstrations(capsys, patch_session, refs, tmp_path):
    from recorders.recover import recover_session

    plain = [e for e in refs[0].episodes if e not in refs[0].demo_episodes]
    if not plain:
        pytest.skip("every recorded episode reached a model failure; no session without demonstrations to build")
    copy = tmp_path / "no-demos"
    shutil.copytree(patch_session, copy, ignore=shutil.ignore_patterns("cache"))
    for e in refs[0].demo_episodes:
        (copy / "episodes" / f"episode_{e:06d}.mcap").unlink()
    recover_session(copy)  # the real tool rebuilds the derived data of the remaining episodes
    capsys.readouterr()
    for job in ("skill", "initiation", "vae"):
        err = one_line_error(capsys, ["train", job, "--session", str(copy), "--out", str(tmp_path / "m")])
        assert "hold none" in err
    err = one_line_error(capsys, ["train", "all", "--session", str(copy), "--out", str(tmp_path / "m")])
    assert not (tmp_path / "m").exists()


@pytest.mark.slow
def test_demos_beyond_the_session(capsys, patch_session, refs, tmp_path):
    n = len(refs[0].demo_episodes) + 1
    err = one_line_error(capsys, ["train", "initiation", "--session", str(patch_session), "--demos", str(n), "--out", str(tmp_path / "m")])
    assert f"--demos {n} asks for more demonstrations" in err


@pytest.mark.slow
def test_train_then_models_info(capsys, patch_session, tmp_path):
    out = tmp_path / "models" / "init"
    assert main(["train", "initiation", "--session", str(patch_session), "--quiet", "--out", str(out)]) == 0
    capsys.readouterr()
    assert main(["models", "info", str(out)]) == 0
    text = capsys.readouterr().out
    assert text.startswith("init: initiation (bundle schema 1.0")
    assert str(patch_session) in text and "heldout_inside" in text
    assert main(["models", "info", str(out), "--json"]) == 0
    doc = json.loads(capsys.readouterr().out)
    assert doc["model_type"] == "initiation" and doc["sessions"][0]["mode"] == "patch"
    assert sorted(p.name for p in out.parent.iterdir()) == ["init"]  # no temp directories left
