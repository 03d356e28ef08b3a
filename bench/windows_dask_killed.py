"""IPOPT's windows on an external Dask cluster with a worker killed halfway (issue 30, item 3).

    python bench/windows_dask_killed.py --points 100000            # JSON to bench/windows_dask_killed.json

Starts a ``dask scheduler`` and two ``dask worker`` processes (no nanny, one thread each) on this
machine, solves a generated copy of ``problems/milling_path_10000.toml`` (``points`` raised,
``knot_every`` = M/100, ``window_points``) serially and then on that cluster, and kills (SIGKILL)
the worker that holds a window once half the windows are done. Both solves compute the file's
warm start (the DP on the knots: deterministic) in this process; the workers get its slices. The cluster's plan must equal the serial windowed plan bit for bit.
"""

from __future__ import annotations

import argparse
import json
import os
import signal
import socket
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT / "bench"))
from windows_million import problem_text  # noqa: E402  (the same generated path)


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--points", type=int, default=100000)
    ap.add_argument("--window", type=int, default=2000)
    ap.add_argument("--out", default=str(ROOT / "bench" / "windows_dask_killed.json"))
    args = ap.parse_args()

    import nlpplan
    from distributed import Client

    from nlpplan import progress
    from nlpplan.files.windows_dask import dask_runner
    from nlpplan.planning.solvers import solve
    from nlpplan.planning.solvers.windows import running_windows

    tmp = Path(tempfile.mkdtemp(prefix="nlpplan_killed_"))
    path = tmp / f"milling_path_{args.points}.toml"
    path.write_text(problem_text(args.points, args.window), encoding="utf-8")
    P = nlpplan.load_problem(path)
    t = time.perf_counter()
    serial = solve(P, "ipopt")          # the file's warm start (the DP on the knots), computed by each solve
    t_serial = time.perf_counter() - t

    port = _free_port()
    address = f"tcp://127.0.0.1:{port}"
    env = dict(os.environ)
    sched = subprocess.Popen([sys.executable, "-m", "distributed.cli.dask_scheduler", "--host", "127.0.0.1",
                              "--port", str(port), "--no-dashboard"], env=env,
                             stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    workers = [subprocess.Popen([sys.executable, "-m", "distributed.cli.dask_worker", address, "--nthreads", "1",
                                 "--no-nanny", "--no-dashboard"], env=env,
                                stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL) for _ in range(2)]
    killed: list = []
    try:
        deadline = time.monotonic() + 120
        while True:
            try:
                with Client(address, timeout="5s") as c:
                    c.wait_for_workers(2, timeout=120)
                break
            except OSError:
                if time.monotonic() > deadline:
                    raise
                time.sleep(0.5)
        watch = Client(address, timeout="30s")
        pids = watch.run(os.getpid)

        def kill_halfway(stage, done, total):
            if killed or not total or done < total // 2:
                return
            busy = {w: keys for w, keys in watch.processing().items() if keys and w in pids}
            if busy:
                victim = sorted(busy)[0]
                os.kill(pids[victim], signal.SIGKILL)
                killed.append({"done": done, "total": total, "keys": [str(k) for k in busy[victim]],
                               "pid": pids[victim], "at_s": time.perf_counter() - t})

        info: dict = {}
        t = time.perf_counter()
        try:
            with progress.reporting(kill_halfway), running_windows(dask_runner(scheduler=address, info=info)):
                dask = solve(P, "ipopt")
        finally:
            watch.close()
        t_dask = time.perf_counter() - t
    finally:
        for p in workers + [sched]:
            p.kill()
            p.wait()
    codes = {p.pid: p.returncode for p in workers}
    out = {"points": args.points, "window_points": args.window, "windows": len(serial.extra["windows"]),
           "serial_s": t_serial, "dask_s": t_dask, "killed": killed,
           "victim_exit": codes.get(killed[0]["pid"]) if killed else None,
           "bit_for_bit": bool(np.array_equal(dask.q, serial.q)) and dask.fun == serial.fun,
           "max_abs_dq_rad": float(np.max(np.abs(dask.q - serial.q))), "success": bool(dask.success),
           "serial_success": bool(serial.success), "fun_um": serial.fun * 1e6, "load": os.getloadavg(),
           "date": time.strftime("%Y-%m-%d %H:%M UTC", time.gmtime())}
    Path(args.out).write_text(json.dumps(out, indent=1))
    print(json.dumps(out))


if __name__ == "__main__":
    main()
