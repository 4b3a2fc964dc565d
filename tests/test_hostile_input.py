"""Hostile input, property-based (hypothesis): malformed instance JSON, profile TOML and
command-line arguments. Every one must give exactly one line ``error: <where>: <what>`` on
stderr and exit status 2 from ``footstep_opt.cli.main`` (called in-process), never a
traceback and never a run. The module prints how many malformed inputs it tried."""

from __future__ import annotations

import contextlib
import io
import json
import math
import re
import tempfile
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from footstep_opt.cli import main
from footstep_opt.experiments.instance_gen import random_instance
from footstep_opt.solvers import BACKENDS

# One worker runs the whole module (``--dist loadgroup``), so that the count of inputs
# tried, summed over its tests, is seen by the last test.
pytestmark = pytest.mark.xdist_group("hostile_input")

LINE = re.compile(r"^error: [^\n]+?: [^\n]+$")
COUNT = {"instance": 0, "profile": 0, "argv": 0}
N_EACH = 250  # examples per test: 5 tests x 250 >= 1,000 malformed inputs per run
SETTINGS = settings(
    max_examples=N_EACH,
    deadline=None,
    database=None,
    suppress_health_check=[HealthCheck.too_slow, HealthCheck.filter_too_much],
)
WORK = Path(tempfile.mkdtemp(prefix="hostile_"))


def _refused(argv: list[str], kind: str) -> str:
    """Run the CLI; assert one ``error:`` line and exit status 2; return the line."""
    err, out = io.StringIO(), io.StringIO()
    with contextlib.redirect_stderr(err), contextlib.redirect_stdout(out):
        try:
            code = main(argv)
        except SystemExit as e:  # argparse --help/--version only
            code = e.code
    COUNT[kind] += 1
    lines = err.getvalue().strip().splitlines()
    assert code == 2, (argv, code, err.getvalue(), out.getvalue())
    assert len(lines) == 1, (argv, lines)
    assert LINE.match(lines[0]), (argv, lines[0])
    assert "Traceback" not in err.getvalue()
    return lines[0]


# --------------------------------------------------------------------------------------
# Instance JSON
# --------------------------------------------------------------------------------------

GOOD = random_instance(np.random.default_rng(0), horizon=2).to_dict()
REQUIRED = list(GOOD)
ARRAYS = [k for k, v in GOOD.items() if isinstance(v, list)]
junk = st.one_of(
    st.text(max_size=8),
    st.none(),
    st.booleans(),
    st.dictionaries(st.text(max_size=3), st.integers(), max_size=2),
    st.lists(st.text(max_size=3), min_size=1, max_size=3),
)


def _set_first_number(v, x):
    """Replace the first number of a (nested) list by ``x``."""
    if isinstance(v, list):
        out = list(v)
        out[0] = _set_first_number(out[0], x)
        return out
    return x


@st.composite
def bad_instance(draw) -> str:
    d = json.loads(json.dumps(GOOD))
    kind = draw(
        st.sampled_from(
            ["drop", "unknown", "type", "shape", "nonfinite", "horizon", "lambda", "sigma",
             "order", "negative", "toplevel", "text"]
        )
    )  # fmt: skip
    if kind == "drop":
        del d[draw(st.sampled_from(REQUIRED))]
    elif kind == "unknown":
        d[draw(st.text(min_size=1, max_size=8).filter(lambda k: k not in GOOD and k != "meta"))] = 1
    elif kind == "type":
        k = draw(st.sampled_from(REQUIRED))
        d[k] = draw(junk.filter(lambda v, k=k: not (isinstance(v, list) and v == GOOD[k])))
    elif kind == "shape":
        k = draw(st.sampled_from(ARRAYS))
        how = draw(st.sampled_from(["drop_row", "add_row", "row_len"]))
        if how == "drop_row" or len(d[k]) == 0:
            d[k] = d[k][:-1]
        elif how == "add_row":
            d[k] = d[k] + [d[k][-1]]
        elif isinstance(d[k][0], list):
            d[k][0] = d[k][0] + [0.0]
        else:
            d[k] = [d[k]]
    elif kind == "nonfinite":
        k = draw(st.sampled_from([*ARRAYS, "lambda", "sigma_min", "sigma_max"]))
        x = float("nan") if k in ("z_min", "z_max") else draw(
            st.sampled_from([float("nan"), float("inf"), float("-inf")])
        )  # fmt: skip
        d[k] = _set_first_number(d[k], x)
    elif kind == "horizon":
        d["horizon"] = draw(
            st.one_of(
                st.integers(max_value=0),
                st.floats(allow_nan=False),
                st.just(True),
                st.integers(min_value=3, max_value=10**6),
            )  # fmt: skip
        )
    elif kind == "lambda":
        d["lambda"] = draw(st.floats(max_value=0.0, allow_nan=False, allow_infinity=False))
    elif kind == "sigma":
        if draw(st.booleans()):
            d["sigma_min"] = draw(st.floats(max_value=1.0, allow_nan=False, allow_infinity=False))
        else:
            d["sigma_max"] = d["sigma_min"] - draw(st.floats(min_value=1e-6, max_value=1e6))
    elif kind == "order":
        lo, hi = draw(st.sampled_from([("u_min", "u_max"), ("z_min", "z_max")]))
        d[lo], d[hi] = d[hi], d[lo]
        d[lo][0][0] = d[hi][0][0] + draw(st.floats(min_value=1e-6, max_value=1e3))
    elif kind == "negative":
        k = draw(st.sampled_from(["alpha", "beta"]))
        d[k] = _set_first_number(d[k], -draw(st.floats(min_value=1e-9, max_value=1e9)))
    elif kind == "toplevel":
        return json.dumps(draw(st.one_of(st.lists(st.integers(), max_size=3), st.integers(),
                                         st.text(max_size=5), st.none())))  # fmt: skip
    else:  # text that is not JSON at all
        t = draw(st.text(max_size=30))
        try:
            json.loads(t)
            t = "{" + t
        except (ValueError, RecursionError):
            pass
        return t
    return json.dumps(d)


@SETTINGS
@given(bad_instance())
def test_malformed_instance_json_is_refused(text):
    f = WORK / "inst.json"
    f.write_text(text, encoding="utf-8")
    _refused(["solve", "--instance", str(f), "--json", str(WORK / "out.json")], "instance")


@SETTINGS
@given(st.binary(min_size=1, max_size=64).filter(lambda b: not _utf8(b)))
def test_binary_instance_file_names_the_file(data):
    f = WORK / "bin.json"
    f.write_bytes(data)
    line = _refused(["solve", "--instance", str(f), "--json", str(WORK / "o.json")], "instance")
    assert str(f) in line


def _utf8(b: bytes) -> bool:
    try:
        b.decode("utf-8")
    except UnicodeDecodeError:
        return False
    return True


# --------------------------------------------------------------------------------------
# Profile TOML
# --------------------------------------------------------------------------------------


def _toml_value(v) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, int):
        return str(v)
    if isinstance(v, float):
        if math.isnan(v):
            return "nan"
        if math.isinf(v):
            return "inf" if v > 0 else "-inf"
        return repr(v)
    if isinstance(v, str):
        return json.dumps(v)  # a TOML basic string
    if isinstance(v, list):
        return "[" + ", ".join(_toml_value(x) for x in v) + "]"
    if isinstance(v, dict):
        return "{" + ", ".join(f"{json.dumps(k)} = {_toml_value(x)}" for k, x in v.items()) + "}"
    raise TypeError(v)


def _toml(d: dict) -> str:
    return "".join(f"{json.dumps(k)} = {_toml_value(v)}\n" for k, v in d.items())


GOOD_PROFILE = {
    "name": "mine",
    "L": [0.3, 0.35, 0.25],
    "W": [0.05, -0.05, 0.0],
    "approach_steps": 4,
    "push": [{"step": 2, "force": [100.0, -20.0], "t_start": 0.05, "t_end": 0.15}],
}
toml_junk = st.one_of(
    st.text(max_size=6),
    st.booleans(),
    st.integers(),
    st.lists(st.text(max_size=3), min_size=1, max_size=3),
    st.dictionaries(st.sampled_from("abc"), st.integers(), min_size=1, max_size=2),
)
far = st.floats(min_value=0.6 + 1e-6, max_value=1e12, allow_nan=False)


@st.composite
def bad_profile(draw) -> str:
    d = json.loads(json.dumps(GOOD_PROFILE))
    kind = draw(
        st.sampled_from(
            ["drop", "unknown", "type", "lengths", "empty", "nonfinite", "reach_L", "reach_W",
             "cross", "approach", "exit", "flat", "push", "syntax"]
        )
    )  # fmt: skip
    if kind == "drop":
        del d[draw(st.sampled_from(["name", "L", "W"]))]
    elif kind == "unknown":
        d[draw(st.sampled_from(["l", "stones", "Name", "approach", "pushes"]))] = 1
    elif kind == "type":
        k = draw(st.sampled_from(["name", "L", "W"]))
        v = draw(toml_junk)
        if k == "name" and isinstance(v, str) and v.strip():
            v = 7
        if k in ("L", "W") and isinstance(v, list) and not v:
            v = "x"
        d[k] = v
    elif kind == "lengths":
        d["W"] = d["W"] + [0.0] * draw(st.integers(1, 3))
    elif kind == "empty":
        d["L"], d["W"] = [], []
    elif kind == "nonfinite":
        k = draw(st.sampled_from(["L", "W"]))
        d[k][draw(st.integers(0, 2))] = draw(st.sampled_from([math.nan, math.inf, -math.inf]))
    elif kind == "reach_L":
        d["L"][draw(st.integers(0, 2))] = draw(far) * draw(st.sampled_from([1.0, -1.0]))
    elif kind == "reach_W":  # outward beyond W_l_max + box: stone 1 is a left-foot stone
        d["W"][0] = draw(st.floats(min_value=0.27 + 1e-6, max_value=1e9))
    elif kind == "cross":  # inward past the minimum lateral distance
        d["W"][0] = -draw(st.floats(min_value=0.18 + 1e-6, max_value=1e9))
    elif kind == "approach":
        bad = st.one_of(st.integers(max_value=-1), st.floats(), toml_junk)
        ok = lambda v: isinstance(v, int) and not isinstance(v, bool) and v >= 0  # noqa: E731
        d["approach_steps"] = draw(bad.filter(lambda v: not ok(v)))
    elif kind == "exit":
        d["exit_steps"] = draw(st.one_of(st.integers(max_value=-1), st.integers(min_value=11),
                                         st.floats(), st.text(max_size=3)))  # fmt: skip
    elif kind == "flat":
        d["flat"] = draw(st.one_of(st.integers(), st.text(max_size=4), st.floats(0, 1)))
    elif kind == "push":
        p = d["push"][0]
        how = draw(
            st.sampled_from(
                ["not_table", "no_step", "no_force", "step_type", "step_range", "force_len",
                 "force_type", "t_neg", "t_order", "unknown"]
            )
        )  # fmt: skip
        if how == "not_table":
            d["push"] = [draw(st.one_of(st.integers(), st.text(max_size=3)))]
        elif how == "no_step":
            del p["step"]
        elif how == "no_force":
            del p["force"]
        elif how == "step_type":
            p["step"] = draw(st.one_of(st.floats(), st.text(max_size=3), st.booleans()))
        elif how == "step_range":
            p["step"] = draw(st.one_of(st.integers(max_value=0), st.integers(min_value=4)))
        elif how == "force_len":
            p["force"] = draw(st.lists(st.floats(-1e3, 1e3), max_size=5).filter(
                lambda f: len(f) != 2))  # fmt: skip
        elif how == "force_type":
            p["force"] = [draw(st.one_of(st.text(max_size=3), st.just(math.nan))), 1.0]
        elif how == "t_neg":
            p["t_start"] = -draw(st.floats(min_value=1e-6, max_value=10.0))
        elif how == "t_order":
            p["t_end"] = p["t_start"] - draw(st.floats(min_value=0.0, max_value=10.0))
        else:
            p["when"] = 1
    else:  # broken TOML syntax
        broken = ["= 3\n", "L = [\n", "[[push]\n", "name = \n", "x = 'unterm\n", '"k" = 1 2\n']
        return _toml(d) + draw(st.sampled_from(broken))
    return _toml(d)


@SETTINGS
@given(bad_profile())
def test_malformed_profile_toml_is_refused(text):
    f = WORK / "prof.toml"
    f.write_text(text, encoding="utf-8")
    line = _refused(["run", "--sim", "rom", "--profile", str(f), "--out", str(WORK / "r")],
                    "profile")  # fmt: skip
    assert str(f) in line  # the error names the file


@SETTINGS
@given(st.binary(min_size=1, max_size=64).filter(lambda b: not _utf8(b)))
def test_binary_profile_file_names_the_file(data):
    f = WORK / "bin.toml"
    f.write_bytes(data)
    line = _refused(["run", "--profile", str(f), "--out", str(WORK / "r")], "profile")
    assert str(f) in line and "UTF-8" in line


# --------------------------------------------------------------------------------------
# Command-line arguments
# --------------------------------------------------------------------------------------

not_float = st.text(min_size=1, max_size=6).filter(lambda s: not _is_float(s) and
                                                    not s.startswith("-"))  # fmt: skip
bad_pos_int = st.one_of(st.integers(max_value=0).map(str), not_float)
name_like = st.text(alphabet="abcdefghijklmnopqrstuvwxyz-_0123456789", min_size=1, max_size=10)


def _is_float(s: str) -> bool:
    try:
        float(s)
    except ValueError:
        return False
    return True


@st.composite
def bad_argv(draw) -> list[str]:
    out = str(WORK / "cli")
    cmd = draw(st.sampled_from(["run", "sweep"]))
    base = [cmd, "--sim", "rom", "--profile", "II", "--steps", "1", "--out", out]
    if cmd == "sweep":
        base += ["--seeds", "0:1"]
    opt = draw(
        st.sampled_from(
            ["L", "L_far", "L_on_II", "horizon", "steps", "seed", "backend", "planner", "z",
             "ankle", "beta", "profile", "unknown_flag", "missing_out", "command", "seeds",
             "workers"]
        )
    )  # fmt: skip
    if opt == "L":
        return [*base, "--L", draw(not_float)]
    if opt == "L_far":
        prof = draw(st.sampled_from(["I", "flat"]))
        v = draw(far) * draw(st.sampled_from([1.0, -1.0]))
        return [*base[:3], "--profile", prof, "--L", repr(v), *base[5:]]
    if opt == "L_on_II":
        return [*base, "--W", repr(draw(st.floats(-0.1, 0.1)))]
    if opt == "horizon":
        return [*base, "--horizon", draw(bad_pos_int)]
    if opt == "steps":
        v = draw(st.integers(max_value=0))  # (more stones than the course has: all of them)
        return [*base[:5], "--steps", str(v), *base[7:]]
    if opt == "seed":
        if cmd == "sweep":
            return [*base[:-2], "--seeds", draw(st.sampled_from(["a:b", "5:5", "3:1", ",", "x"]))]
        return [*base, "--seed", str(draw(st.integers(max_value=-1)))]
    if opt == "backend":
        b = draw(name_like.filter(lambda s: s not in BACKENDS and not s.endswith("-rti")))
        return [*base, "--backend", b]
    if opt == "planner":
        return [*base, "--planner", draw(name_like.filter(lambda s: s not in ("mpc", "qp")))]
    if opt == "z":
        flag, ok = draw(st.sampled_from([("--z-target", ("next", "paper")),
                                         ("--z-bounds", ("soft", "hard")),
                                         ("--stones", ("exact", "paper"))]))  # fmt: skip
        return [*base, flag, draw(name_like.filter(lambda s, ok=ok: s not in ok))]
    if opt == "ankle":
        return [*base, "--ankle", draw(name_like.filter(lambda s: s not in ("on", "off")))]
    if opt == "beta":
        v = draw(st.one_of(st.floats(max_value=0.0), st.just(math.nan), st.just(math.inf)))
        return [*base, f"--beta-base={v!r}"]
    if opt == "profile":
        known = ("I", "II", "III", "IV", "PUSH", "FLAT", "ZIGZAG", "PUSH_EXAMPLE")
        p = draw(name_like.filter(lambda s: s.upper() not in known))
        return [*base[:3], "--profile", p, *base[5:]]
    if opt == "unknown_flag":
        return [*base, "--" + draw(name_like.filter(lambda s: not s.startswith("-"))) + "x"]
    if opt == "missing_out":
        i = base.index("--out")
        return base[:i] + base[i + 2 :]
    if opt == "command":
        return [draw(name_like.filter(lambda s: s not in ("run", "sweep", "solve", "bench",
                                                         "viability", "plot", "compare",
                                                         "paper", "calibrate", "certify",
                                                         "tune")))]  # fmt: skip
    if opt == "seeds":
        return ["viability", "--seeds", draw(st.sampled_from(["a:b", "5:5", "x", "9:2"])),
                "--out", out]  # fmt: skip
    return [*base, "--workers", draw(st.integers(max_value=0).map(str))] if cmd == "sweep" else [
        *base, "--horizon", "0"]  # fmt: skip


@SETTINGS
@given(bad_argv())
def test_malformed_arguments_are_refused(argv):
    _refused(argv, "argv")


def test_at_least_a_thousand_malformed_inputs_were_tried():
    """Runs last in this module (pytest keeps file order)."""
    assert sum(COUNT.values()) >= 1000, COUNT
