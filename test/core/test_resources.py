"""core/resources.py: the package share, and every file name a parameter or command line gives."""

import pytest

from crawler_sm_adrc.core import resources


def test_path_files_by_name_and_by_file(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    assert resources.resolve_path_file("U") == resources.resolve(resources.PATH_FILES["u"])
    assert resources.resolve_path_file("v").is_file()
    own = tmp_path / "mine.csv"
    own.write_text("0,0\n1,0\n")
    assert resources.resolve_path_file("mine.csv") == own
    assert resources.resolve_path_file(resources.PATH_FILES["u"]) == resources.resolve(resources.PATH_FILES["u"])
    with pytest.raises(ValueError, match="neither 'u', 'v'"):
        resources.resolve_path_file("w")


def test_find_file_names_what_is_missing(tmp_path):
    with pytest.raises(ValueError, match="gains file '/no/such.yaml' not found"):
        resources.find_file("/no/such.yaml", "gains file")


def test_file_parameters_ignore_the_working_directory(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    assert resources.resolve_parameter_file("") is None
    assert resources.resolve_parameter_file("config/params.yaml") == resources.share_dir() / "config/params.yaml"
    assert resources.resolve_parameter_file(str(tmp_path / "x.yaml")) == tmp_path / "x.yaml"


def test_presets_by_name_or_file(tmp_path):
    assert resources.preset_path("grass", "terrain") == resources.config_path("terrain", "grass.yaml")
    own = tmp_path / "mine.yaml"
    assert resources.preset_path(str(own), "plant") == own
