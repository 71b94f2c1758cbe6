"""Every numeric option of train.py and evaluate.py, given a zero, a negative, a NaN, an infinity
and absurd values: refused before any work in one line with exit status 2, or accepted, never a
traceback.

The work itself is stubbed: ``run_training`` and ``load_policy`` raise ``Started``, so that an
accepted value ends the case at the point where training or loading would begin (the memory
check before compiling still runs), and no case trains or evaluates.
"""

from __future__ import annotations

import argparse

import pytest

from snntd3_jax.cli import evaluate, train
from snntd3_jax.config import FIELD_SECTIONS, SECTIONS, TrainConfig
from tests.cli.test_cli import TINY_ARGS
from tests.helpers import ROOT

VALUES = ("0", "-1", "nan", "-inf", "1e30", "1e39", "1" + "0" * 30)
RELEASED = ROOT / "checkpoints" / "reacher3d_snn"


class Started(Exception):
    """Raised by the stubs where the work would start."""


def numeric_options(parser: argparse.ArgumentParser) -> list[tuple[str, str]]:
    """(option, "int" or "float") for every option of ``parser`` that takes a number."""
    return [(a.option_strings[0], a.type.__name__) for a in parser._actions
            if a.option_strings and getattr(a.type, "__name__", None) in ("int", "float")]


def with_option(base: list[str], option: str, value: str) -> list[str]:
    """``base`` with ``option`` set to ``value`` (replaced where ``base`` sets it)."""
    args = list(base)
    if option in args:
        del args[args.index(option):args.index(option) + 2]
    return [*args, f"{option}={value}"]  # "=": a value such as -1 is not taken for an option


def outcome(capsys, module, args: list[str]):
    """("refused", stderr) or ("started", what the stub was given); anything else fails the test."""
    capsys.readouterr()
    try:
        code = module.main(args)
    except Started as started:
        assert capsys.readouterr().err == "", args
        return "started", started.args[0]
    except SystemExit as exit_:  # argparse
        code = exit_.code
    err = capsys.readouterr().err
    assert code == 2, (args, code, err)
    assert err.count("\n") == 1 and err.startswith(f"{module.PROG}: error: ") and "Traceback" not in err, (args, err)
    return "refused", err


def must_refuse(field: str | None, kind: str, value: str) -> bool:
    """What the config's declared ranges say about ``value`` for ``field`` (False: no claim)."""
    number = float(value)
    if number != number or abs(number) == float("inf") or (kind == "int" and "e" in value):
        return True
    if field is None:
        return False
    section = SECTIONS[FIELD_SECTIONS[field]]
    if number <= 0 and field in section.POSITIVE + section.ABOVE_ZERO:
        return True
    if number < 0 and field in section.NON_NEGATIVE:
        return True
    if abs(number) > (2**31 - 1 if kind == "int" else 3.5e38):  # the device's int32 and float32
        return True
    return field in section.AT_MOST and number > section.AT_MOST[field]


def test_every_numeric_option_of_train_is_refused_in_one_line_or_accepted(tmp_path, capsys, monkeypatch):
    def started(config, run_dir, **kwargs):
        raise Started(config)

    monkeypatch.setattr("snntd3_jax.training.run_dir.run_training", started)
    options = numeric_options(train.build_parser())
    assert len(options) > 30 and ("--devices", "int") in options
    base = [*TINY_ARGS, "--out", str(tmp_path / "run")]
    counts = {"refused": 0, "started": 0}
    for option, kind in options:
        field = option[2:].replace("-", "_") if option[2:].replace("-", "_") in FIELD_SECTIONS else None
        for value in VALUES:
            result, detail = outcome(capsys, train, with_option(base, option, value))
            counts[result] += 1
            if must_refuse(field, kind, value):
                assert result == "refused", (option, value)
            if result == "started" and field is not None:
                assert isinstance(detail, TrainConfig) and getattr(
                    getattr(detail, FIELD_SECTIONS[field]), field) == (int(value) if kind == "int" else float(value))
    assert counts["refused"] > counts["started"] > 20, counts


@pytest.mark.parametrize("option, value, words", [
    ("--num-envs", "100000000", "envs"),  # a billion-row buffer and a hundred million envs' states
    ("--buffer-size", "2000000000", "replay buffer"),
    ("--hidden", "1000000", "networks"),
    ("--eval-episodes", "1000000000", "evaluation envs"),
    ("--critic-widths", "2000000000", "networks"),
    ("--total-steps", "2147483647", "int32"),
])
def test_sizes_that_cannot_fit_are_refused_before_compiling(tmp_path, capsys, monkeypatch, option, value, words):
    monkeypatch.setattr("snntd3_jax.training.run_dir.run_training", lambda *a, **k: pytest.fail("it trained"))
    result, err = outcome(capsys, train, with_option([*TINY_ARGS, "--out", str(tmp_path / "run")], option, value))
    assert result == "refused" and words in err, err


def test_every_numeric_option_of_evaluate_is_refused_in_one_line_or_accepted(tmp_path, capsys, monkeypatch):
    def started(path, *args, **kwargs):
        raise Started(path)

    monkeypatch.setattr("snntd3_jax.policy.loader.load_policy", started)
    options = numeric_options(evaluate.build_parser())
    assert sorted(options) == [("--episodes", "int"), ("--radius", "float"), ("--seed", "int"),
                               ("--success-radius", "float")]
    base = ["--checkpoint", str(RELEASED)]
    # seed 0, and a success radius that every target lies within; no other count, seed or radius here works
    legal = {("--seed", "0"), ("--success-radius", "1e30"), ("--success-radius", "1" + "0" * 30)}
    for option, kind in options:
        for value in VALUES:
            result, _ = outcome(capsys, evaluate, with_option(base, option, value))
            assert result == ("started" if (option, value) in legal else "refused"), (option, value)
        assert outcome(capsys, evaluate, with_option(base, option, "1" if kind == "int" else "0.01"))[0] == "started"
    for seconds in ("0", "-1", "nan", "1e30"):
        result, _ = outcome(capsys, evaluate, [*base, "--imu", "synthetic", f"--calibration=start:{seconds}"])
        assert result == ("started" if seconds == "1e30" else "refused"), seconds
