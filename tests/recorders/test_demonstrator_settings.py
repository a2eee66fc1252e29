"""The observation-only demonstrator's settings: set from ``record --demonstrator``, stored in
the manifest, read back by resume, recover and the trainers; older manifests read as the
demonstrator that recorded them."""

from __future__ import annotations

import json

import pytest

from patchdata.experts.observed import LEGACY_SEARCH, SearchConfig, parse_search_settings, search_config_of


def test_settings_parse_to_their_fields_types():
    assert parse_search_settings(["strategy=slide", "seated_drop_m=0.009", "max_steps=300", "raster_on_piece=true"]) == {
        "strategy": "slide",
        "seated_drop_m": 0.009,
        "max_steps": 300,
        "raster_on_piece": True,
    }
    assert parse_search_settings([]) == {}


@pytest.mark.parametrize(
    "pair, needle",
    [
        ("depth=0.01", "KEY one of strategy"),
        ("seated_drop_m=", "use KEY=VALUE"),
        ("seated_drop_m=deep", "takes a float value"),
        ("raster_on_piece=maybe", "takes a bool value"),
        ("strategy=zigzag", "choose one of spiral, slide, raster"),
    ],
)
def test_a_bad_setting_is_named_with_the_fix(pair, needle):
    with pytest.raises(ValueError, match=needle):
        parse_search_settings([pair])


def test_a_manifest_without_the_settings_reads_as_the_legacy_demonstrator():
    from recorders.config import RecorderConfig, recorder_config_of

    old = RecorderConfig(expert="observed").to_dict()
    del old["demonstrator"]
    assert search_config_of(old) == SearchConfig(**LEGACY_SEARCH)
    assert recorder_config_of(old).demonstrator.strategy == "slide"
    new = RecorderConfig(expert="observed", demonstrator=SearchConfig(seated_drop_m=0.009)).to_dict()
    assert recorder_config_of(json.loads(json.dumps(new))).demonstrator == SearchConfig(seated_drop_m=0.009)
    assert SearchConfig().strategy == "spiral"


@pytest.mark.slow
def test_record_stores_the_demonstrator_it_ran_and_training_reads_it(tmp_path):
    """One observed episode recorded from the CLI with a straight slide: the manifest, each
    episode's config attachment and the trainer's session reference carry the settings."""
    from patchdata.cli import main
    from patchdata.dataset.mcap_episode import read_episode
    from trainers.sessions import open_session

    root = tmp_path / "slide"
    argv = ["record", "--episodes", "1", "--trials", "9", "--camera-size", "48", "--expert", "observed"]
    argv += ["--demonstrator", "strategy=slide", "--demonstrator", "seated_drop_m=0.009", "--out", str(root)]
    assert main(argv) == 0
    stored = json.loads((root / "manifest.json").read_text())["config"]["demonstrator"]
    assert stored["strategy"] == "slide" and stored["seated_drop_m"] == 0.009
    ep = read_episode(root / "episodes" / "episode_000000.mcap", with_images=False)
    assert json.loads(ep.attachments["config.json"])["recorder"]["demonstrator"] == stored
    assert open_session(root).demonstrator == SearchConfig(strategy="slide", seated_drop_m=0.009)
