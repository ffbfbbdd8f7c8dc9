"""Lists of numbers on the command line: ``--eps -2,-1,0`` as written, in every command that takes one."""

from __future__ import annotations

import argparse
import subprocess

import pytest

from clients.testing import teachd_command
from server.cli import build_parser
from sim.cli_args import comma_list

# Every option of a teachd command that takes a list of numbers (sim/ and clients/ register them).
LISTS = [
    (["bench", "sequence"], "eps"), (["bench", "sequence"], "levels"), (["bench", "estimators"], "eps"),
    (["bench", "continuous"], "eps"), (["bench", "trajectory", "--plot", "x.png"], "eps"),
    (["fit-adaptive"], "eps"), (["fit-adaptive"], "levels"), (["demo"], "eps"),
]


@pytest.mark.parametrize("command, option", LISTS)
@pytest.mark.parametrize("spelling", ["separate", "joined"])
def test_a_list_with_negative_numbers_is_taken_as_written(command, option, spelling):
    text = "-2,-1,0" if option == "eps" else "5,10"
    expected = [-2.0, -1.0, 0.0] if option == "eps" else [5, 10]
    argv = [*command, f"--{option}", text] if spelling == "separate" else [*command, f"--{option}={text}"]
    args = build_parser().parse_args(argv)
    assert getattr(args, option) == expected


def test_other_options_after_a_negative_list_still_parse():
    args = build_parser().parse_args(["bench", "sequence", "--eps", "-1e-3, 2", "--levels", "-3,4", "--repeats", "2"])
    assert (args.eps, args.levels, args.repeats) == ([-0.001, 2.0], [-3, 4], 2)


@pytest.mark.parametrize("text", ["", " , ", "a,b", "1,,x"])
def test_a_bad_list_is_refused_with_what_is_wrong(text):
    with pytest.raises(argparse.ArgumentTypeError, match=r"comma-separated|one float"):
        comma_list(float)(text)


def test_the_command_says_what_is_wrong_with_a_list():
    done = subprocess.run([*teachd_command(), "bench", "sequence", "--eps", "-2,x"], capture_output=True, text=True,
                          timeout=120, check=False)
    assert done.returncode == 2 and "--eps" in done.stderr and "comma-separated list of float" in done.stderr
    assert "expected one argument" not in done.stderr
