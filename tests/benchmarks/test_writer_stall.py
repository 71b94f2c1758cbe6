"""benchmarks/writer_stall.py: the loop thread's waits while a TensorBoard writer opens on another."""

import pytest

from benchmarks import writer_stall


def test_our_writer_opens_without_holding_up_the_loop(capsys):
    data = writer_stall.main(["--writer", "own", "--seconds", "1.5"])
    [row] = data["rows"]
    assert row["error"] is None and row["open_s"] < 0.5
    assert row["calls"] > 1000 and 0 < row["longest_call_s"] < 1.0  # a loaded CI machine may pause a call
    assert "| own |" in capsys.readouterr().out


def test_a_writer_that_is_not_installed_is_reported_not_raised(monkeypatch):
    def missing(which, folder):
        raise ModuleNotFoundError("No module named 'tensorboardX'")

    monkeypatch.setattr(writer_stall, "_open_writer", missing)
    row = writer_stall.measure("tensorboardx", 0.7)
    assert row["open_s"] < 0.5 and "tensorboardX" in row["error"]
    assert "ModuleNotFoundError" in writer_stall.render_markdown({"rows": [row]})


def test_bad_options_are_named(capsys):
    with pytest.raises(SystemExit):
        writer_stall.main(["--seconds", "0.2"])
    assert "more than 0.5" in capsys.readouterr().err
