"""Outside check of `roboscope eval` over the crafted checkpoint folders of
tests/policies/checkpoint_corpus.py: each folder is evaluated by the real command line (the
`roboscope` entry point's `app`) in a process of its own, forked from one that has imported
LeRobot and torch once (a fresh interpreter per folder would take ~15 s each). Each child's
stdout and stderr go to files; a case counts as a traceback when its stderr holds "Traceback".
Peak memory is each child's own (``os.wait4``'s rusage). The network is blocked in each child
(`socket.getaddrinfo`, `socket.socket.connect` raise), and a try to reach it is counted.

    uv run python scripts/checkpoint_corpus_check.py [ROOT]      (ROOT: a scratch folder)
"""

from __future__ import annotations

import json
import os
import signal
import sys
import tempfile
import time
from pathlib import Path

sys.path[:0] = [str(Path(__file__).resolve().parents[1] / "tests" / d) for d in ("policies", "")]

import checkpoint_corpus

TIMEOUT_S = 300


def block_network(marker: Path) -> None:
    """Every name lookup and connection from here on fails, and writes `marker` (what it tried)."""
    import socket

    def blocked(*args, **kwargs):
        with marker.open("a") as f:
            f.write(f"{args[1:] if args and isinstance(args[0], socket.socket) else args}\n")
        raise OSError("network blocked by the corpus check")

    socket.getaddrinfo = blocked
    socket.create_connection = blocked
    socket.socket.connect = blocked
    socket.socket.connect_ex = blocked


def run_case(args: list[str], out: Path) -> tuple[int, float, int]:
    """(exit status, seconds, peak RSS in kB) of `roboscope ARGS` in a forked child."""
    from roboscope_gym.cli import app

    t0 = time.monotonic()
    pid = os.fork()
    if pid == 0:  # the child: the command line, as the console script runs it
        try:
            for fd, name in ((1, "stdout"), (2, "stderr")):
                f = os.open(out / name, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o644)
                os.dup2(f, fd)
            signal.alarm(TIMEOUT_S)
            block_network(out / "network")
            app(args=args, prog_name="roboscope")
        except SystemExit as e:
            sys.stdout.flush()
            sys.stderr.flush()
            os._exit(e.code if isinstance(e.code, int) else 1)
        except BaseException:  # noqa: BLE001 - what the console script would print
            import traceback

            traceback.print_exc()
            sys.stderr.flush()
            os._exit(1)
        os._exit(0)
    _, status, usage = os.wait4(pid, 0)
    code = os.waitstatus_to_exitcode(status)
    return code, time.monotonic() - t0, usage.ru_maxrss


def main() -> None:
    root = Path(sys.argv[1]) if len(sys.argv) > 1 else Path(tempfile.mkdtemp(prefix="ckpt-corpus-"))
    import lerobot.policies.factory  # noqa: F401 - imported once, before the forks
    import torch  # noqa: F401

    import roboscope_gym.policies.evaluate  # noqa: F401

    import roboscope_gym

    print(f"roboscope_gym from {Path(roboscope_gym.__file__).parent}", flush=True)
    cases = checkpoint_corpus.build(root / "cases")
    rows = []
    for name, case in cases.items():
        out = root / "out" / case.path.name
        out.mkdir(parents=True, exist_ok=True)
        code, secs, rss = run_case(checkpoint_corpus.eval_args(case), out)
        err = (out / "stderr").read_text(errors="replace")
        lines = [ln for ln in err.splitlines() if ln.strip()]
        row = {"case": name, "folder": case.path.name, "exit": code, "s": round(secs, 1), "peak_rss_mb": rss // 1024,
               "traceback": "Traceback" in err, "error_line": next((ln for ln in lines if ln.startswith("error:")), ""),
               "stderr_lines": len(lines), "names_field": case.expect in err, "expected_exit": case.exit,
               "network": (out / "network").exists()}
        rows.append(row)
        print(f"{name:45s} exit {code:4d} {secs:6.1f} s {row['peak_rss_mb']:6d} MB "
              f"{'TRACEBACK ' if row['traceback'] else ''}{'NETWORK ' if row['network'] else ''}"
              f"{row['error_line'][:150]}", flush=True)
    (root / "summary.json").write_text(json.dumps(rows, indent=1))
    tb = sum(r["traceback"] for r in rows)
    refuse = [r for r in rows if r["expected_exit"] == 2]
    ok = sum(r["exit"] == 2 and not r["traceback"] and r["stderr_lines"] == 1 and r["names_field"] for r in refuse)
    ran = [r["case"] for r in refuse if r["exit"] == 0]
    runs = [f"{r['case']}: exit {r['exit']}" for r in rows if r["expected_exit"] == 0]
    print(f"{len(rows)} cases: {tb} tracebacks; of the {len(refuse)} to refuse, {ok} refused with one error line "
          f"naming the field, {len(ran)} ran (exit 0) {ran}; to run: {runs}; tried the network: "
          f"{[r['case'] for r in rows if r['network']]}; peak RSS {max(r['peak_rss_mb'] for r in rows)} MB; "
          f"{root / 'summary.json'}")


if __name__ == "__main__":
    main()
