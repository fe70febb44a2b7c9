"""Data folders are found from a checkout and from an installed wheel's layout."""

import shutil

import pytest

from proxemo_sim import paths


def test_checkout_layout():
    assert (paths.data_dir("assets") / "jackal" / "jackal.xml").is_file()
    assert (paths.scenario_dir() / "social_nav.toml").is_file()


def test_installed_layout(tmp_path, monkeypatch):
    # A wheel puts the folders under proxemo_sim/_data (pyproject's force-include).
    pkg = tmp_path / "site-packages" / "proxemo_sim"
    (pkg / "_data").mkdir(parents=True)
    shutil.copytree(paths.data_dir("assets"), pkg / "_data" / "assets")
    monkeypatch.setattr(paths, "_PACKAGE", pkg)
    assert paths.asset("jackal", "scene.xml") == pkg / "_data" / "assets" / "jackal" / "scene.xml"
    with pytest.raises(FileNotFoundError, match="'envs' not found"):
        paths.data_dir("envs")
    with pytest.raises(ValueError, match="unknown data folder"):
        paths.data_dir("weights")
