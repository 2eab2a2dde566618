"""thetaplan.folders: the user's cache folder, in the order a user can set it."""

from pathlib import Path

from thetaplan.folders import user_cache


def test_the_cache_folder_is_thetaplans_then_xdgs_then_the_homes(monkeypatch, tmp_path):
    monkeypatch.setenv("THETAPLAN_CACHE", str(tmp_path / "mine"))
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "xdg"))
    assert user_cache() == tmp_path / "mine"
    monkeypatch.delenv("THETAPLAN_CACHE")
    assert user_cache() == tmp_path / "xdg" / "thetaplan"
    monkeypatch.delenv("XDG_CACHE_HOME")
    monkeypatch.setenv("HOME", str(tmp_path / "home"))
    assert user_cache() == Path(tmp_path / "home" / ".cache" / "thetaplan")
