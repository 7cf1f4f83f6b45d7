"""The one ``NAME=VALUE`` parser (orchestrator.params) and the argparse value types every subcommand shares.

Four assignment parsers and three sets of argparse validators had once grown different rules; these tests pin
the one left: its accepted names, its messages, and that nothing but the project's error type ever escapes.
"""

from __future__ import annotations

import argparse
import re

import pytest
from hypothesis import given
from hypothesis import strategies as st

from orchestrator import CosimError, UsageError
from orchestrator.cli.types import assignment, from_parser, number, positive_int, positive_number
from orchestrator.params import NAME_PATTERN, parse_assignment, split_assignment

# every name the test suite, the docs and the paper's commands give to --param, --input or a campaign option
NAMES_IN_USE = [
    "controller.sigma",
    "controller.law",
    "plant.k_I",
    "plant.t_uncertainty",
    "command.theta_t_on",
    "sub.spring.k",
    "gain.k",
    "law",
    "use_eso",
    "theta",
    "x[1]",
    "a.b",
]


# ------------------------------------------------------------------------------------------ split_assignment


@pytest.mark.parametrize("name", NAMES_IN_USE)
def test_every_name_in_use_is_accepted(name):
    assert split_assignment(f"{name}=0.1", "--param") == (name, "0.1")


@pytest.mark.parametrize(
    ("text", "expected"),
    [
        ("  controller.sigma = 0.1  ", ("controller.sigma", "0.1")),
        ("a=b=c", ("a", "b=c")),  # split at the first '=' only: a value may hold '='
        ("name=", ("name", "")),  # an empty String parameter
        ("s= two words ", ("s", "two words")),
    ],
)
def test_split_strips_both_sides_at_the_first_equals_sign(text, expected):
    assert split_assignment(text, "--param") == expected


@pytest.mark.parametrize("text", ["k", "", "=1", " = 1", "1a=2", "a b=3", "a-b=1", "a(1)=2", "é=1"])
def test_malformed_texts_name_the_option_and_what_was_expected(text):
    with pytest.raises(UsageError) as info:
        split_assignment(text, "--grid", example="NAME=VALUES")
    assert str(info.value) == f"--grid '{text}': expected NAME=VALUES"


def test_empty_value_is_refused_only_when_asked():
    assert split_assignment("a.b= ", "--param") == ("a.b", "")
    with pytest.raises(UsageError, match=r"^--uniform 'a\.b= ': expected NAME=LO,HI$"):
        split_assignment("a.b= ", "--uniform", example="NAME=LO,HI", allow_empty=False)


def test_usage_error_is_a_cosim_error_and_a_value_error():
    # CosimError: exit 1 when raised by a command; ValueError: from_parser makes it exit 2 while parsing
    assert issubclass(UsageError, CosimError) and issubclass(UsageError, ValueError)


def test_parse_assignment_keeps_the_message_of_cosim_run():
    with pytest.raises(UsageError, match=r"^--param 'gain\.k': expected COMPONENT\.VARIABLE=VALUE$"):
        parse_assignment("gain.k")
    value = parse_assignment(" gain.k = 2.5 ")
    assert (value.name, value.value, value.origin) == ("gain.k", "2.5", "--param")


@given(st.text(alphabet=st.sampled_from("ab_1.[]= \t-é\n"), max_size=20) | st.text(max_size=20))
def test_any_text_splits_exactly_or_raises_usage_error(text):
    """Either ``name=value`` is the text (stripped, no space around the first '='), or a UsageError."""
    try:
        name, value = split_assignment(text, "--param")
    except UsageError as exc:
        assert str(exc).startswith("--param '")
        return
    assert NAME_PATTERN.fullmatch(name)
    assert name + "=" + value == re.sub(r"\s*=\s*", "=", text.strip(), count=1)


@given(name=st.from_regex(NAME_PATTERN, fullmatch=True), value=st.text(max_size=10).map(str.strip))
def test_every_well_formed_pair_round_trips(name, value):
    assert split_assignment(f" {name} = {value}", "--param") == (name, value)


# --------------------------------------------------------------------------------------- argparse value types


@pytest.mark.parametrize(
    ("convert", "text", "message"),
    [
        (number, "soon", "'soon' is not a number"),  # tests/integration/test_reliability.py asserts this text
        (positive_number, "x", "'x' is not a number"),
        (positive_number, "inf", "'inf' is not a finite number"),
        (positive_number, "nan", "'nan' is not a finite number"),
        (positive_number, "0", "0 must be > 0"),
        (positive_number, "-1.5", "-1.5 must be > 0"),
        (positive_int, "1.5", "'1.5' is not a whole number"),
        (positive_int, "0", "0 must be > 0"),  # tests/cli/test_campaign_cli.py asserts this text (--samples 0)
        (positive_int, "-3", "-3 must be > 0"),
    ],
)
def test_bad_values_raise_argument_type_errors_with_the_reason(convert, text, message):
    with pytest.raises(argparse.ArgumentTypeError) as info:
        convert(text)
    assert str(info.value) == message


def test_good_values_convert():
    assert number("-1e-3") == -1e-3 and number("inf") == float("inf")  # the library names what a range means
    assert positive_number("0.005") == 0.005
    assert positive_int("4") == 4 and isinstance(positive_int("4"), int)


def test_assignment_returns_the_text_unchanged_or_a_usage_error():
    check = assignment("--param", "COMPONENT.VARIABLE=VALUE")
    assert check(" controller.sigma = 0.1") == " controller.sigma = 0.1"
    with pytest.raises(argparse.ArgumentTypeError, match=r"^--param 'sigma': expected COMPONENT\.VARIABLE=VALUE$"):
        check("sigma")
    with pytest.raises(argparse.ArgumentTypeError):
        assignment("--grid", allow_empty=False)("a.b=")


def test_from_parser_keeps_the_name_and_turns_value_errors_into_usage_errors():
    def parse_weight(text: str) -> float:
        if text != "heavy":
            raise ValueError(f"--weight '{text}': expected heavy")
        return 1.0

    convert = from_parser(parse_weight)
    assert convert.__name__ == "parse_weight" and convert("heavy") == 1.0
    with pytest.raises(argparse.ArgumentTypeError, match=r"^--weight 'light': expected heavy$"):
        convert("light")


def test_a_bad_value_is_a_usage_error_exit_2(capsys):
    parser = argparse.ArgumentParser(prog="cosim x")
    parser.add_argument("--jobs", type=positive_int)
    parser.add_argument("--param", type=assignment("--param"), action="append")
    for argv, message in ((["--jobs", "0"], "argument --jobs: 0 must be > 0"),
                          (["--param", "k"], "argument --param: --param 'k': expected NAME=VALUE")):  # fmt: skip
        with pytest.raises(SystemExit) as info:
            parser.parse_args(argv)
        assert info.value.code == 2
        assert message in capsys.readouterr().err
