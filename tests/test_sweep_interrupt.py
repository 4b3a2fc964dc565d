"""Ctrl-C of a parallel sweep: every worker ends within seconds, the finished rows stay in
``episodes.csv`` and the same command resumes; a second SIGINT leaves no worker behind."""

from __future__ import annotations

import csv
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
HANG_S = 60.0  # a sweep still alive this long after SIGINT hangs


def _children(pid: int) -> set[int]:
    """Process ids whose parent is ``pid`` (from /proc)."""
    out = set()
    for d in Path("/proc").iterdir():
        if not d.name.isdigit():
            continue
        try:
            stat = (d / "stat").read_text()
        except OSError:
            continue
        ppid = int(stat.rsplit(")", 1)[1].split()[1])
        if ppid == pid:
            out.add(int(d.name))
    return out


def _alive(pid: int) -> bool:
    try:
        stat = Path(f"/proc/{pid}/stat").read_text()
    except OSError:
        return False
    return stat.rsplit(")", 1)[1].split()[0] != "Z"


def _rows(out: Path) -> list[dict]:
    if not (out / "episodes.csv").exists():
        return []
    with (out / "episodes.csv").open(newline="") as fh:
        return [r for r in csv.DictReader(fh) if r.get("seed")]


def _default_sigint() -> None:
    signal.signal(signal.SIGINT, signal.SIG_DFL)


def _start(out: Path) -> subprocess.Popen:
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    cmd = [sys.executable, "-m", "footstep_opt.cli", "sweep", "--sim", "rom", "--profile",
           "III", "--steps", "6", "--seeds", "0:60", "--workers", "2",
           "--out", str(out)]  # fmt: skip
    return subprocess.Popen(
        cmd,
        env=env,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        start_new_session=True,
        # a user's terminal delivers SIGINT; a job started in the background of a
        # non-interactive shell inherits it ignored (and Python then never raises
        # KeyboardInterrupt): give the sweep the terminal's default
        preexec_fn=_default_sigint,
    )


def _wait_rows(p: subprocess.Popen, out: Path, n: int) -> set[int]:
    """Wait until ``n`` rows are written; return the sweep's worker processes."""
    t0 = time.monotonic()
    while len(_rows(out)) < n:
        assert p.poll() is None, p.communicate()
        assert time.monotonic() - t0 < 300, "no row written"
        time.sleep(0.2)
    workers = _children(p.pid)
    assert workers, "the sweep runs no worker processes"
    return workers


def _interrupt(p: subprocess.Popen, times: int, gap_s: float) -> int:
    for i in range(times):
        os.killpg(p.pid, signal.SIGINT)  # as a terminal's Ctrl-C: the whole group
        if i + 1 < times:
            time.sleep(gap_s)
    try:
        return p.wait(timeout=HANG_S)
    except subprocess.TimeoutExpired:
        os.killpg(p.pid, signal.SIGKILL)
        p.wait()
        pytest.fail(f"the sweep still ran {HANG_S:.0f} s after SIGINT")


@pytest.mark.parametrize(("times", "gap_s"), [(1, 0.0), (2, 0.3), (3, 0.05)])
def test_ctrl_c_ends_every_worker_and_keeps_the_rows(
    tmp_path: Path, times: int, gap_s: float
) -> None:
    out = tmp_path / "s"
    p = _start(out)
    workers = _wait_rows(p, out, 2)
    rc = _interrupt(p, times, gap_s)
    err = p.stderr.read().decode()
    assert rc == 130, err
    assert "Traceback" not in err, err
    deadline = time.monotonic() + 10.0
    while any(_alive(w) for w in workers) and time.monotonic() < deadline:
        time.sleep(0.1)
    left = [w for w in workers if _alive(w)]
    for w in left:
        os.kill(w, signal.SIGKILL)
    assert not left, f"worker processes left after the sweep ended: {left}"
    kept = _rows(out)
    assert len(kept) >= 2
    assert not (out / ".sweep.lock").exists()
    keys = {(r["seed"], r.get("trial")) for r in kept}
    assert len(keys) == len(kept)  # no torn or doubled rows
