"""cell.toml: the shipped file is valid, paths resolve, mistakes are reported."""

from __future__ import annotations

import pytest

from cell.settings import DEFAULT_CONFIG, SettingsError, load_settings


def test_shipped_config_is_the_embedded_default(monkeypatch, tmp_path):
    monkeypatch.setenv("STATE_DIRECTORY", str(tmp_path / "state"))
    s = load_settings()
    assert s.cell.id == "cell1" and s.key_prefix == "tracecell/cell1"
    assert s.driver.kind == "sim"
    assert s.zenoh.config == DEFAULT_CONFIG.parent / "zenoh.json5" and s.zenoh.config.is_file()
    assert s.cell.state_dir == tmp_path / "state"


def test_relative_paths_resolve_against_the_file(tmp_path):
    (tmp_path / "cell.toml").write_text('[cell]\nid = "c2"\nstate_dir = "st"\n[zenoh]\nconfig = "z.json5"\n')
    s = load_settings(tmp_path / "cell.toml")
    assert s.cell.state_dir == tmp_path / "st" and s.zenoh.config == tmp_path / "z.json5"


@pytest.mark.parametrize(
    "text",
    ['[cell]\nidd = "x"\n', '[planning]\nmethod = "nope"\n', '[driver]\nkind = "ur"\n', "[cell\n", '[jobs]\nmax_queued = 0\n'],
)
def test_mistakes_are_errors(tmp_path, text):
    (tmp_path / "cell.toml").write_text(text)
    with pytest.raises(SettingsError):
        load_settings(tmp_path / "cell.toml")


def test_missing_file(tmp_path):
    with pytest.raises(SettingsError, match="cannot read"):
        load_settings(tmp_path / "none.toml")
