"""Hostile inputs to the command line: generated ``run``, ``sweep``, ``solve``, ``bench``,
``viability`` and ``plot`` command lines, profile TOML files and instance JSON files, each
against an output folder pre-seeded with sentinel files; counts tracebacks, hangs and files
lost or rewritten.

    python -m footstep_studies.hostile_inputs --inputs 1200 --seed 0 --out runs/hostile

Every input is drawn from a seeded generator (``--seed``): sizes past and at their limits
(horizon, steps, approach steps, stones, pushes, seeds, instances, workers, time limits),
malformed numbers and names, profile files (TOML with wrong, huge, non-finite or missing
fields, too many stones or pushes, broken syntax, binary), instance files (wrong shapes and
values, horizons past the limit, broken JSON), and output paths that must be refused
(a file, a folder under a file, a read-only folder, a name longer than the file system
allows, a folder holding a file of an output's name that this tool did not write). A few
inputs are valid and small (ROM, one to three stones), so that a command that does run
is checked too.

Each input runs through ``footstep_opt.cli.main`` in this process, under a 30 s alarm;
one in ``--subprocess-every`` (default 25) also runs as ``python -m footstep_opt.cli`` in a
subprocess (a 30 s timeout), so that what a shell sees is checked as well. For each run:

* a *traceback*: an exception out of ``main`` (in-process), or ``Traceback`` on stderr;
* a *hang*: still running after 30 s;
* a *file lost or rewritten*: a sentinel file of the output folder (one with an unrelated
  name, and for half of the inputs one with an output's name and foreign content) missing
  or with other bytes afterwards;
* a *bad refusal*: exit status 2 without exactly one line ``error: ...`` on stderr.

Prints those counts and the exit statuses, writes ``OUT/hostile.json`` (counts and the
first examples of each finding); exit status 0 when the first four counts are 0.
Feeds docs/outputs.md ("Output folders") and docs/cli.md (limits, exit status);
``tests/test_hostile_run.py`` runs a small version.
"""

from __future__ import annotations

import argparse
import contextlib
import hashlib
import io
import json
import math
import os
import random
import shutil
import signal
import subprocess
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

HANG_S = 30
ROOT = Path(__file__).resolve().parents[1]

# Output file names, and foreign content for them (this tool never wrote it).
FOREIGN = {
    "episodes.csv": "a,b\n1,2\n",
    "summary.json": '{"mine": true}\n',
    "steps.csv": "x,y\n3,4\n",
    "bench.json": "[1, 2, 3]\n",
    "viability.csv": "seed;ok\n",
    "aggregate.json": "{}\n",
    "footprints.png": "not a picture\n",
}
FOREIGN_FOR = {
    "run": ["summary.json", "steps.csv", "footprints.png"],
    "sweep": ["episodes.csv", "aggregate.json"],
    "bench": ["bench.json"],
    "viability": ["viability.csv"],
    "plot": ["footprints.png"],
}


class Hang(BaseException):
    """Raised by the alarm: the input ran past :data:`HANG_S`."""


@dataclass
class Case:
    """One generated input: a command line (``{out}`` is the output folder, ``{work}`` the
    case's scratch folder) and the files it needs."""

    kind: str
    argv: list[str]
    files: dict[str, bytes] = field(default_factory=dict)
    foreign: str | None = None  # an output name to pre-seed with foreign content
    out_kind: str = "folder"  # folder | file-json | taken | under-file | read-only | long


# --------------------------------------------------------------------------------------
# Generators
# --------------------------------------------------------------------------------------


def _junk_number(r: random.Random) -> str:
    return r.choice(
        ["nan", "inf", "-inf", "1e309", "-1", "0", "-0", "1.5", "abc", "", " ", "0x10",
         "1_000", "٣", "1e-400", "9" * 40, "-" + "9" * 30, "4,5", "--", "None", "true"]
    )  # fmt: skip


def _size(r: random.Random, lo: int, hi: int) -> str:
    """A value around, at or far past the range ``lo..hi``."""
    return str(
        r.choice([lo - 1, lo, hi, hi + 1, hi * 10, 10**9, 10**18, 10**40, -(10**12),
                  r.randint(lo, hi)])
    )  # fmt: skip


def _run_argv(r: random.Random) -> tuple[list[str], bool]:
    """A ``run`` command line; True when it is meant to be valid."""
    from footstep_opt import limits as L

    base = ["run", "--sim", "rom", "--profile", r.choice(["II", "III", "I", "flat"]),
            "--steps", str(r.randint(1, 3))]  # fmt: skip
    if r.random() < 0.08:
        return [*base, "--horizon", str(r.randint(1, 6)), "--out", "{out}"], True
    opt = r.choice(["--horizon", "--steps", "--seed", "--L", "--W", "--beta-base", "--pushes",
                    "--trial", "--backend", "--planner", "--z-bounds", "--ankle", "--sim",
                    "--profile", "--qp-weights", "--qp-solver"])  # fmt: skip
    if opt == "--horizon":
        v = _size(r, 1, L.MAX_HORIZON) if r.random() < 0.7 else _junk_number(r)
    elif opt == "--steps":
        v = _size(r, 1, L.MAX_STONES) if r.random() < 0.7 else _junk_number(r)
    elif opt == "--seed":
        v = _size(r, 0, L.MAX_SEED) if r.random() < 0.7 else _junk_number(r)
    elif opt == "--pushes":
        k = _size(r, 1, L.MAX_PUSHES)
        lo, hi = r.uniform(-100, 100), r.uniform(-100, 100)
        v = r.choice([f"random:{k}:10:20", f"random:1:{_junk_number(r)}:5", "random", "x:1:2:3",
                      f"random:2:{lo:.1f}:{hi:.1f}"])  # fmt: skip
    elif opt == "--trial":
        v = _size(r, 0, 999)
    elif opt in ("--L", "--W", "--beta-base"):
        v = _junk_number(r) if r.random() < 0.6 else repr(r.uniform(-1e6, 1e6))
    elif opt == "--sim":
        v = r.choice(["ROM", "mujoco2", "", "rom "])
    elif opt == "--profile":
        v = r.choice(["", "V", "../../etc/passwd", "II,III", "/nonexistent.toml", "\u00e9",
                      "field", "I" * 300])  # fmt: skip
    else:
        v = r.choice(["", "x", "ipopt2", "sqp-", "sqp-nosuch", "mccormick-pw0-osqp",
                      "mccormick-pw999999999-osqp", "bnb-", "-rti", "on", "maybe",
                      "1:2:3", "1:2:3:4:nan"])  # fmt: skip
    return [*base, f"{opt}={v}", "--out", "{out}"], False


def _sweep_argv(r: random.Random) -> tuple[list[str], bool]:
    from footstep_opt import limits as L

    base = ["sweep", "--sim", "rom", "--profile", "III", "--steps", "1"]
    if r.random() < 0.06:
        return [*base, "--seeds", f"0:{r.randint(1, 2)}", "--out", "{out}"], True
    opt = r.choice(["--seeds", "--horizon", "--workers", "--trials", "--backend", "--planner",
                    "--profile", "--engine", "--z-target"])  # fmt: skip
    if opt == "--seeds":
        a = r.choice([0, -1, 5, 10**12, L.MAX_SEED])
        b = a + r.choice([0, -1, 1, 2, L.MAX_SEEDS + 1, 10**9, 10**18])  # no long valid run
        v = r.choice([f"{a}:{b}", f"{b}:{a}", ",".join(["1"] * r.randint(0, 3)), "1:2:3",
                      _junk_number(r), ",".join(str(i) for i in range(L.MAX_SEEDS + 1))
                      if r.random() < 0.02 else "0:0"])  # fmt: skip
    elif opt == "--horizon":
        v = ",".join(_size(r, 1, L.MAX_HORIZON) for _ in range(r.randint(1, 3)))
    elif opt == "--workers":
        v = _size(r, 1, L.MAX_WORKERS)
    elif opt == "--trials":
        v = str(r.choice([0, -1, 2, 1001, 10**9, 10**30]))  # no long valid run
    elif opt == "--engine":
        v = r.choice(["dask2", "", "LOCAL"])
    else:
        v = ",".join(r.choice(["ipopt", "", "x", "mpc", "qp", "III", "nope"])
                     for _ in range(r.randint(1, 4)))  # fmt: skip
    argv = [*base, f"{opt}={v}", "--out", "{out}"]
    if opt != "--seeds":
        argv += ["--seeds", "0:1"]
    return argv, False


def _bench_argv(r: random.Random) -> tuple[list[str], bool]:
    from footstep_opt import limits as L

    cmd = r.choice(["bench", "certify", "viability"])
    if cmd == "viability":
        return ["viability", "--profile", r.choice(["II", "x"]),
                f"--seeds={r.choice(['0:0', '-1:1', '0:' + str(10**9), 'a:b', '3'])}",
                "--out", "{out}"], False  # fmt: skip
    opt = r.choice(["--instances", "--horizon", "--seed", "--scaling-instances",
                    "--time-limit" if cmd == "certify" else "--qp-solvers"])  # fmt: skip
    if opt == "--time-limit":
        v = r.choice(["0", "-1", "nan", "inf", "1e12", "x"])
    elif opt == "--qp-solvers":
        v = r.choice(["nosuch", ",,", "daqp,nosuch"])
    elif opt == "--horizon":
        v = _size(r, 1, L.MAX_HORIZON)
    elif opt == "--seed":
        v = str(r.choice([-1, 2**40, 10**30]))
    else:
        v = r.choice([str(L.MAX_INSTANCES + 1), "0", "-5", str(10**15), "x"])
    if cmd == "certify" and opt == "--scaling-instances":
        opt = "--scip-instances"
    # small by default (the option drawn comes last and wins): a valid draw stays short
    small = ["--instances", "2", "--no-scaling"] if cmd == "bench" else [
        "--instances", "2", "--scip-instances", "0", "--time-limit", "0.2"]  # fmt: skip
    return [cmd, *small, f"{opt}={v}", "--out", "{out}"], False


def _toml_value(v: Any) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, float):
        return (
            "nan" if math.isnan(v) else ("inf" if v > 0 else "-inf") if math.isinf(v) else repr(v)
        )
    if isinstance(v, int):
        return str(v)
    if isinstance(v, str):
        return json.dumps(v)
    if isinstance(v, list):
        return "[" + ", ".join(_toml_value(x) for x in v) + "]"
    raise TypeError(v)


def _profile(r: random.Random) -> bytes:
    """A profile TOML file, mostly malformed."""
    from footstep_opt import limits as L

    n = r.choice([0, 1, 3, 5, L.MAX_STONES + 1, 3000])
    d: dict[str, Any] = {
        "name": r.choice(["mine", "", "x" * 500, "\u00e9t\u00e9", 7]),
        "L": [round(r.uniform(0.2, 0.4), 3) for _ in range(n)],
        "W": [round(r.uniform(-0.05, 0.05), 3) for _ in range(n)],
    }
    how = r.choice(["approach", "lengths", "values", "push", "extra", "exit", "binary",
                    "syntax", "ok"])  # fmt: skip
    if how == "approach":
        d["approach_steps"] = r.choice([-1, 0, L.MAX_APPROACH_STEPS + 1, 10**8, 10**18, 2.5,
                                        "6", True])  # fmt: skip
    elif how == "lengths" and n:
        d["W"] = d["W"][:-1]
    elif how == "values" and n:
        d["L"][r.randrange(n)] = r.choice([math.nan, math.inf, 1e300, -5.0, "a"])
    elif how == "push":
        k = r.choice([1, L.MAX_PUSHES + 1, 2000])
        pushes = "".join(
            f"[[push]]\nstep = {r.choice([1, 0, 10**9])}\nforce = [{r.uniform(-300, 300):.1f}, "
            f"0.0]\nt_start = {r.choice([0.1, -1.0, 1e300])}\nt_end = 0.2\n"
            for _ in range(k)
        )
        return (_toml(d) + pushes).encode()
    elif how == "extra":
        d[r.choice(["stones", "l", "approach", "x"])] = 1
    elif how == "exit":
        d["exit_steps"] = r.choice([-1, 11, 10**9, "2"])
    elif how == "binary":
        return bytes(r.randrange(256) for _ in range(r.randint(1, 64))) + b"\xff"
    elif how == "syntax":
        return (_toml(d) + r.choice(["L = [\n", "[[push]\n", "= 3\n", "name = \n"])).encode()
    return _toml(d).encode()


def _toml(d: dict[str, Any]) -> str:
    return "".join(f"{json.dumps(k)} = {_toml_value(v)}\n" for k, v in d.items())


def _instance(r: random.Random) -> bytes:
    """An instance JSON file, mostly malformed."""
    import numpy as np

    from footstep_opt import limits as L
    from footstep_opt.experiments.instance_gen import random_instance

    n = r.choice([1, 2, 4, L.MAX_HORIZON, L.MAX_HORIZON + 1, 64])
    d = random_instance(np.random.default_rng(r.randrange(2**31)), n).to_dict()
    how = r.choice(["ok", "horizon", "shape", "value", "drop", "text", "huge"])
    if how == "horizon":
        d["horizon"] = r.choice([0, -1, 10**9, 10**30, 2.5, "4", None, True])
    elif how == "shape":
        k = r.choice(["u_des", "z_des", "alpha", "beta", "u_min"])
        d[k] = d[k][:-1] if r.random() < 0.5 else d[k] + d[k][:1]
    elif how == "value":
        k = r.choice(["lambda", "sigma_min", "sigma_max"])
        d[k] = r.choice([0.0, -1.0, 1e308, "x", None, [1.0]])
    elif how == "drop":
        del d[r.choice(list(d))]
    elif how == "text":
        return r.choice([b"", b"{", b"[]", b"null", b"\xff\xfe", b"[" * 100000])
    elif how == "huge":
        return b'{"horizon": 4, "pad": "' + b"x" * (17 * 1024 * 1024) + b'"}'
    return json.dumps(d).encode()


def generate(n: int, seed: int) -> list[Case]:
    """``n`` cases from the seeded generator."""
    r = random.Random(seed)
    cases: list[Case] = []
    for _ in range(n):
        kind = r.choices(["run", "sweep", "solve", "profile", "instance", "bench", "plot",
                          "out"], weights=[20, 15, 8, 20, 15, 8, 4, 10])[0]  # fmt: skip
        files: dict[str, bytes] = {}
        out_kind = "folder"
        if kind == "run":
            argv, _ = _run_argv(r)
        elif kind == "sweep":
            argv, _ = _sweep_argv(r)
        elif kind == "bench":
            argv, _ = _bench_argv(r)
            kind = argv[0]
        elif kind == "profile":
            files["p.toml"] = _profile(r)
            cmd = r.choice(["run", "sweep", "viability"])
            argv = [cmd, "--profile", "{work}/p.toml", "--out", "{out}"]
            if cmd == "run":
                argv += ["--sim", "rom", "--steps", "2"]
            elif cmd == "sweep":
                argv += ["--sim", "rom", "--steps", "1", "--seeds", "0:1"]
            else:
                argv += ["--seeds", "0:1"]
            kind = cmd
        elif kind in ("solve", "instance"):
            files["i.json"] = _instance(r)
            backend = r.choice(["ipopt", "sqp-osqp", "mccormick-daqp", "nosuch", "bnb"])
            argv = ["solve", "--instance", "{work}/i.json", "--backend", backend,
                    "--json", "{out}/sol.json"]  # fmt: skip
            if backend == "bnb" or r.random() < 0.3:  # bnb: never the 60 s default
                argv += ["--time-limit", r.choice(["0.2", "-1", "nan", "1e9"])]
            kind = "solve"
        elif kind == "plot":
            argv = ["plot", r.choice(["{work}", "{work}/nothing", "{out}"]), "--out", "{out}"]
        else:  # output paths that must be refused
            argv, _ = _run_argv(r) if r.random() < 0.5 else _sweep_argv(r)
            kind = argv[0]
            out_kind = r.choice(["taken", "under-file", "read-only", "long"])
        foreign = None
        if kind in FOREIGN_FOR and r.random() < 0.5:
            foreign = r.choice(FOREIGN_FOR[kind])
        cases.append(Case(kind, argv, files, foreign, out_kind))
    return cases


# --------------------------------------------------------------------------------------
# Running
# --------------------------------------------------------------------------------------


def _digest(p: Path) -> str:
    return hashlib.sha256(p.read_bytes()).hexdigest()


def _prepare(case: Case, work: Path, r: random.Random) -> tuple[list[str], dict[Path, str]]:
    """The case's command line with its paths, and the sentinel files' digests."""
    work.mkdir(parents=True)
    for name, data in case.files.items():
        (work / name).write_bytes(data)
    out = work / "out"
    sentinels: dict[Path, str] = {}
    if case.out_kind == "taken":
        out.write_bytes(os.urandom(32))
        sentinels[out] = _digest(out)
        target = str(out)
    elif case.out_kind == "under-file":
        (work / "f").write_bytes(b"mine")
        sentinels[work / "f"] = _digest(work / "f")
        target = str(work / "f" / "sub")
    elif case.out_kind == "read-only":
        target = "/sys/kernel" if Path("/sys/kernel").is_dir() else "/proc/1"
    elif case.out_kind == "long":
        target = str(work / ("x" * 300))
    else:
        out.mkdir()
        s = out / "sentinel.txt"
        s.write_bytes(os.urandom(r.randint(1, 64)))
        sentinels[s] = _digest(s)
        if case.foreign:
            f = out / case.foreign
            f.write_text(FOREIGN[case.foreign])
            sentinels[f] = _digest(f)
        target = str(out)
    argv = [a.replace("{out}", target).replace("{work}", str(work)) for a in case.argv]
    return argv, sentinels


def _alarm(signum, frame):  # noqa: ARG001
    raise Hang


def run_in_process(argv: list[str]) -> tuple[int | None, str, str | None]:
    """``(exit status or None on a hang, stderr, traceback text or None)``."""
    from footstep_opt.cli import main

    err, out = io.StringIO(), io.StringIO()
    old = signal.signal(signal.SIGALRM, _alarm)
    signal.alarm(HANG_S)
    tb = None
    code: int | None
    try:
        with contextlib.redirect_stderr(err), contextlib.redirect_stdout(out):
            try:
                code = main(argv)
            except SystemExit as e:  # --help / --version only
                code = int(e.code or 0)
    except Hang:
        code = None
    except Exception as exc:  # noqa: BLE001 - the finding: an exception out of main
        import traceback

        code, tb = -1, "".join(traceback.format_exception(exc))
    finally:
        signal.alarm(0)
        signal.signal(signal.SIGALRM, old)
    text = err.getvalue()
    if tb is None and "Traceback" in text:
        tb = text
    return code, text, tb


def run_subprocess(argv: list[str]) -> tuple[int | None, str, str | None]:
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    try:
        p = subprocess.run([sys.executable, "-m", "footstep_opt.cli", *argv], env=env,
                           capture_output=True, text=True, timeout=HANG_S)  # fmt: skip
    except subprocess.TimeoutExpired:
        return None, "", None
    return p.returncode, p.stderr, p.stderr if "Traceback" in p.stderr else None


def check(n: int, seed: int, out: Path, subprocess_every: int = 25, log=None) -> dict[str, Any]:
    """Run ``n`` generated cases in ``out`` (a scratch folder per case, removed after);
    returns the counts and examples (module docstring)."""
    r = random.Random(seed + 1)
    cases = generate(n, seed)
    counts = {"inputs": 0, "subprocess_runs": 0, "tracebacks": 0, "hangs": 0,
              "files_lost_or_rewritten": 0, "bad_refusals": 0}  # fmt: skip
    exits: dict[str, int] = {}
    by_kind: dict[str, int] = {}
    examples: dict[str, list[Any]] = {k: [] for k in counts}
    t0 = time.perf_counter()
    for i, case in enumerate(cases):
        work = out / f"case{i:05d}"
        argv, sentinels = _prepare(case, work, r)
        runs = [run_in_process]
        if subprocess_every and i % subprocess_every == 0:
            runs.append(run_subprocess)
            counts["subprocess_runs"] += 1
        for run in runs:
            code, err, tb = run(argv)
            exits[str(code)] = exits.get(str(code), 0) + 1
            found = []
            if tb is not None:
                found.append(("tracebacks", tb[-600:]))
            if code is None:
                found.append(("hangs", None))
            lines = err.strip().splitlines()
            if code == 2 and not (len(lines) == 1 and lines[0].startswith("error: ")):
                found.append(("bad_refusals", err[-600:]))
            for p, digest in sentinels.items():
                if not p.is_file() or _digest(p) != digest:
                    found.append(("files_lost_or_rewritten", str(p.relative_to(work))))
            for key, detail in found:
                counts[key] += 1
                if len(examples[key]) < 5:
                    examples[key].append({"argv": argv, "run": run.__name__, "detail": detail})
        counts["inputs"] += 1
        by_kind[case.kind] = by_kind.get(case.kind, 0) + 1
        shutil.rmtree(work, ignore_errors=True)
        if log is not None and (i + 1) % 100 == 0:
            print(f"{i + 1}/{n} inputs, {time.perf_counter() - t0:.0f} s: {counts}", file=log)
    return {"seed": seed, "counts": counts, "by_command": by_kind, "exit_status": exits,
            "wall_s": round(time.perf_counter() - t0, 1),
            "examples": {k: v for k, v in examples.items() if v}}  # fmt: skip


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--inputs", type=int, default=1200, help="generated inputs (default 1200)")
    ap.add_argument("--seed", type=int, default=0, help="generator seed (default 0)")
    ap.add_argument(
        "--subprocess-every",
        type=int,
        default=25,
        help="also run every K-th input as a subprocess (default 25; 0: never)",
    )
    ap.add_argument("--out", default="runs/hostile", help="scratch and report folder")  # fmt: skip
    args = ap.parse_args(argv)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    doc = check(args.inputs, args.seed, out / "cases", args.subprocess_every, log=sys.stderr)
    shutil.rmtree(out / "cases", ignore_errors=True)
    (out / "hostile.json").write_text(json.dumps(doc, indent=2) + "\n")
    c = doc["counts"]
    print(
        f"{c['inputs']} inputs ({c['subprocess_runs']} also as subprocesses; "
        + ", ".join(f"{k} {v}" for k, v in sorted(doc["by_command"].items()))
        + f") in {doc['wall_s']} s: tracebacks {c['tracebacks']}, hangs past {HANG_S} s "
        f"{c['hangs']}, files lost or rewritten {c['files_lost_or_rewritten']}, refusals "
        f"not one error line {c['bad_refusals']}; exit status "
        + ", ".join(f"{k}: {v}" for k, v in sorted(doc["exit_status"].items()))
    )
    bad = c["tracebacks"] + c["hangs"] + c["files_lost_or_rewritten"] + c["bad_refusals"]
    return 0 if bad == 0 else 1


if __name__ == "__main__":
    sys.exit(main())
