"""The CLI contract under random values for every solve flag and config key (issue 16, property test).

Hypothesis draws, for one flag or config key at a time, numbers at and past the bounds, NaN, inf,
negative, huge, empty, unicode and odd strings. Whatever a user can type must never be an internal
error (70) and never a traceback; a failure is one ``sunshade: error:`` line and a documented exit
code; exit 0 only with a finite, physically possible solid angle (0 < Omega < 2 pi sr). The example
counts are bounded so that the two tests take well under a minute.
"""

from __future__ import annotations

import dataclasses
import json
import math
import os

import pytest
from hypothesis import HealthCheck, assume, given, settings
from hypothesis import strategies as st

from sunshade import cli, synthetic
from sunshade.app.config import Settings, setting_key
from sunshade.errors import EXIT_METADATA, EXIT_OK, EXIT_PHYSICS, EXIT_REGION, EXIT_UNREADABLE, EXIT_USAGE

#: Examples per test in CI; SUNSHADE_PROPERTY_EXAMPLES=500 for a longer hunt.
EXAMPLES = int(os.environ.get("SUNSHADE_PROPERTY_EXAMPLES", "40"))
ALLOWED = {EXIT_OK, EXIT_USAGE, EXIT_UNREADABLE, EXIT_METADATA, EXIT_REGION, EXIT_PHYSICS}

#: Flags that name files the run would write or read: their values are paths, not settings.
PATH_FLAGS = {"--plot", "--save-masks", "--truth", "--response", "--config", "--help"}

SPECIAL = ["nan", "NaN", "inf", "-inf", "Infinity", "-1", "0", "-0", "1", "0.5", "1e-308", "5e-324",
           "1e308", "-1e308", "1e309", "99999999999999999999999", "-99999999999999999999", "", " ",
           "é", "\u200b", "٣", "0x10", "1_000", "1,2", "0,0,1,1", "0,0,-1,1", "1e5,0,1,1",
           "0,0,1e9,1", "2024-06-21T12:00+00:00", "24:00", "+99:99", "90,180", "91,0", "nan,nan",
           "cie-1", "srgb", "gamma:-2", "\\xff", "a\nb", "True", "[]", "{}"]


def _value_flags() -> list[str]:
    parser = cli.build_parser("solve")
    sub = next(a for a in parser._actions if a.__class__.__name__ == "_SubParsersAction")
    flags = []
    for action in sub.choices["solve"]._actions:
        if action.option_strings and action.nargs != 0:
            flag = max(action.option_strings, key=len)
            if flag not in PATH_FLAGS:
                flags.append(flag)
    return sorted(flags)


FLAGS = _value_flags()
KEYS = sorted(setting_key(f.name) for f in dataclasses.fields(Settings) if f.name != "provenance")

values = st.one_of(
    st.sampled_from(SPECIAL),
    st.floats(allow_nan=True, allow_infinity=True).map(repr),
    st.integers(-(10 ** 30), 10 ** 30).map(str),
    st.text(st.characters(blacklist_categories=("Cs",), blacklist_characters="\x00"), max_size=12),
)

toml_values = st.one_of(
    st.floats(allow_nan=True, allow_infinity=True).map(
        lambda x: "nan" if math.isnan(x) else ("inf" if x == math.inf else "-inf" if x == -math.inf
                                               else repr(x))),
    st.integers(-(10 ** 30), 10 ** 30).map(str),
    st.sampled_from(["true", "false", '""', '"nan"', '"0,0,1,1"', "[0, 0, 1, 1]", "[0, 0, -1, 1]", "[]",
                     "[1.5, 2, 3, 4]", '"é"', "{a = 1}", '"2024-06-21T12:00+00:00"', "1979-05-27",
                     '"cie-1"', '"gamma:-2"']),
    st.text(st.characters(blacklist_categories=("Cs",), blacklist_characters='\x00"\\'), max_size=12)
    .map(lambda s: json.dumps(s)),
)


@pytest.fixture(scope="module")
def pair(tmp_path_factory):
    root = tmp_path_factory.mktemp("props")
    synthetic.make_pair(root, seed=3, size=(128, 96))
    return str(root / "lit.dng"), str(root / "shadow.dng")


def _bounded(flag: str, value: str) -> bool:
    """Values that are valid but slow (a million bootstrap resamples), left out to keep CI short."""
    if flag in ("--bootstrap", "bootstrap"):
        try:
            return float(value.strip().strip('"')) <= 2000
        except ValueError:
            return True
    return True


def _check_contract(code: int, out: str, err: str, what: str) -> None:
    assert "Traceback" not in err, (what, err)
    assert code in ALLOWED, (what, code, err)  # never 70 for a value a user can type
    assert "encountered in" not in err, (what, err)  # no numpy warning
    if code != EXIT_OK:
        errors = [ln for ln in err.strip().splitlines() if not ln.startswith("sunshade: warning: ")]
        assert len(errors) == 1 and errors[0].startswith("sunshade: error: "), (what, err)
        return
    res = json.loads(out)
    omega = res["sun_solid_angle_sr"]
    assert omega is not None and math.isfinite(omega) and 0 < omega < 2 * math.pi, (what, omega)


@settings(max_examples=EXAMPLES, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(flag=st.sampled_from(FLAGS), value=values)
def test_any_flag_value_keeps_the_contract(pair, capsys, flag, value):
    assume(_bounded(flag, value))
    code = cli.run(["solve", *pair, "--json", "--bootstrap", "0", f"{flag}={value}"])
    cap = capsys.readouterr()
    _check_contract(code, cap.out, cap.err, f"{flag}={value!r}")


@settings(max_examples=EXAMPLES, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(key=st.sampled_from(KEYS), value=toml_values, table=st.booleans())
def test_any_config_value_keeps_the_contract(pair, capsys, tmp_path_factory, key, value, table):
    assume(_bounded(key, value))
    cfg = tmp_path_factory.mktemp("cfg") / "c.toml"
    cfg.write_text(("[solve]\n" if table else "") + f"{key} = {value}\n", encoding="utf-8")
    code = cli.run(["solve", *pair, "--json", "--bootstrap", "0", "--config", str(cfg)])
    cap = capsys.readouterr()
    _check_contract(code, cap.out, cap.err, f"{key} = {value}")
