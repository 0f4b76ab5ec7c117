"""The link commands' argument handling and errors (the zenoh paths: test_link_zenoh.py)."""

from __future__ import annotations

import pytest

from poppy_coach.cli import main


@pytest.fixture
def config(tmp_path):
    path = tmp_path / "config.toml"
    path.write_text("[link]\nsite = \"cli-test\"\n")
    return str(path)


def test_host_with_a_missing_file_is_one_line_error(tmp_path, config, capsys):
    assert main(["host", str(tmp_path / "nothing.txt"), "--config", config]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "nothing.txt" in err[0]


def test_record_refuses_to_overwrite(tmp_path, config, capsys):
    out = tmp_path / "demo.jsonl"
    out.write_text("keep me")
    assert main(["record", str(out), "--config", config]) == 2
    assert "already exists" in capsys.readouterr().err
    assert out.read_text() == "keep me"


def test_bad_site_name_is_a_config_error(tmp_path, config, capsys):
    assert main(["record", str(tmp_path / "new.jsonl"), "--site", "a/b", "--config", config]
                ) == 2
    assert "link.site" in capsys.readouterr().err
    assert not (tmp_path / "new.jsonl").exists()


@pytest.mark.parametrize("argv", [["host", "x.txt", "--speed", "0"],
                                  ["host", "x.txt", "--wait", "-1"],
                                  ["record", "out.jsonl", "--duration", "nan"],
                                  ["link-benchmark", "--rate", "0"]])
def test_non_positive_numbers_are_refused_by_the_parser(argv, capsys):
    with pytest.raises(SystemExit) as done:
        main(argv)
    assert done.value.code == 2
    assert "must be a positive number" in capsys.readouterr().err
