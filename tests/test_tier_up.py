"""The optimised Hessian and Jacobian compiled after the process (planning/solvers/tier_up.py).

Independent truth: the default solve's own plan (the -O1 files must give it bit for bit), the
cache folder's files, and a separate Python process whose exit leaves the compile to a
detached child."""

import os
import subprocess
import sys

import numpy as np
import pytest

import nlpplan
from nlpplan.model import codegen
from nlpplan.planning.solvers import path_nlp, tier_up

from conftest import PROBLEMS

pytestmark = pytest.mark.skipif(codegen.compiler() is None or not sys.platform.startswith("linux"),
                                reason="needs a C compiler and Linux (fork)")


@pytest.fixture
def fresh_cache(tmp_path, monkeypatch):
    monkeypatch.setenv("NLPPLAN_CACHE_DIR", str(tmp_path / "cache"))
    monkeypatch.setenv("NLPPLAN_TIER_UP", "1")
    tier_up._later.clear()
    tier_up._children.clear()
    yield tmp_path / "cache"
    tier_up._later.clear()
    for child in tier_up._children:   # no child left compiling into a folder pytest removes
        child.wait(timeout=300)
    tier_up._children.clear()


def _optimised_files(problem):
    key, layout = path_nlp._library(problem.compiled(), "exact", True)
    return key, layout, [f"{group}_{key}.so" for group in (path_nlp.OPTIMISED_HESSIAN[0], path_nlp.OPTIMISED_JACOBIAN[0])]


def test_a_default_solve_leaves_the_optimised_files_to_a_detached_child_and_the_next_solve_uses_them(fresh_cache):
    problem = nlpplan.load_problem(PROBLEMS / "milling_path.toml")
    first = nlpplan.solve(problem, "ipopt")
    assert first.success and first.extra["optimised_blocks"] is False
    key, layout, names = _optimised_files(problem)
    assert not any((fresh_cache / n).exists() for n in names)
    assert list(tier_up._later) == [(key, tuple(layout))]    # noted for the end of the process
    pid = tier_up.start()                                    # what the process does at exit
    assert pid is not None and pid != os.getpid()
    assert tier_up.start() is None                           # nothing left to do (noted once)
    assert tier_up.wait(180.0)
    assert all((fresh_cache / n).exists() for n in names) and not tier_up.running()
    assert not list(fresh_cache.glob("tier-up-*.jobs")) and not list(fresh_cache.glob("tmp*"))  # nothing left behind
    again = nlpplan.load_problem(PROBLEMS / "milling_path.toml")  # a new process would load it anew
    second = nlpplan.solve(again, "ipopt")
    assert second.extra["optimised_blocks"] is True
    blocks = path_nlp.point_blocks(again.compiled())
    assert blocks.optimised and blocks.libraries["pt_hess"].name.startswith(path_nlp.OPTIMISED_HESSIAN[0] + "_")
    assert second.fun == first.fun and np.array_equal(second.q, first.q)   # bit for bit
    assert second.nit == first.nit
    assert not tier_up._later                                # nothing left for later any more


def test_tier_up_off_keeps_the_default_files_and_notes_nothing(fresh_cache, monkeypatch):
    monkeypatch.setenv("NLPPLAN_TIER_UP", "0")
    problem = nlpplan.load_problem(PROBLEMS / "milling_path.toml")
    comp = problem.compiled()
    path_nlp.point_blocks(comp, codegen="optimised")          # the files are there ...
    fresh = nlpplan.load_problem(PROBLEMS / "milling_path.toml").compiled()
    blocks = path_nlp.point_blocks(fresh)
    assert not blocks.optimised and blocks.libraries["pt_hess"].name.startswith("nlp_hess_")  # ... and unused
    assert not tier_up._later and tier_up.start() is None


def test_one_child_per_cache_a_held_lock_skips_and_a_released_one_does_not(fresh_cache):
    import fcntl

    problem = nlpplan.load_problem(PROBLEMS / "milling_path.toml")
    path_nlp.point_blocks(problem.compiled())
    key, layout, names = _optimised_files(problem)
    assert (key, tuple(layout)) in tier_up._later
    fresh_cache.mkdir(parents=True, exist_ok=True)
    holder = os.open(tier_up.lock_path(), os.O_CREAT | os.O_RDWR)   # another process's child, as the kernel sees it
    try:
        fcntl.flock(holder, fcntl.LOCK_EX | fcntl.LOCK_NB)
        assert tier_up.running() and tier_up.start() is None   # it compiles: this one leaves it be
        assert not any((fresh_cache / n).exists() for n in names)
    finally:
        os.close(holder)                                    # it ended (however: the kernel drops the lock)
    assert tier_up.lock_path().exists() and not tier_up.running()   # a lock file nobody holds blocks nothing
    tier_up._later[(key, tuple(layout))] = (layout, problem.compiled().point_nlp)
    assert tier_up.start(detach=False) == os.getpid()
    assert all((fresh_cache / n).exists() for n in names) and not tier_up.running()


def test_a_process_that_ends_leaves_the_compile_to_a_child_that_outlives_it(fresh_cache):
    script = ("import nlpplan, sys; p = nlpplan.load_problem(sys.argv[1]); "
              "from nlpplan.planning.solvers import path_nlp; path_nlp.point_blocks(p.compiled())")
    env = dict(os.environ, NLPPLAN_CACHE_DIR=str(fresh_cache), NLPPLAN_TIER_UP="1")
    extra_read, extra_write = os.pipe()   # a pipe of the caller's beside stdout and stderr
    try:
        done = subprocess.run([sys.executable, "-c", script, str(PROBLEMS / "milling_path.toml")], env=env,
                              capture_output=True, timeout=300, pass_fds=(extra_write,))
        os.close(extra_write)
        assert done.returncode == 0, done.stderr.decode()
        with os.fdopen(extra_read, "rb") as pipe:
            assert pipe.read() == b""   # EOF: the detached child holds none of the process's pipes
    finally:
        for fd in (extra_read, extra_write):
            try:
                os.close(fd)
            except OSError:
                pass
    problem = nlpplan.load_problem(PROBLEMS / "milling_path.toml")
    _, _, names = _optimised_files(problem)
    # the process has ended and its pipes are closed (capture_output read them to the end); its
    # child holds the lock until the files are in (a -O1 Hessian takes seconds to compile: a
    # child that kept the pipes would have made the reads above wait until it was done)
    assert tier_up.running()
    assert tier_up.wait(180.0)
    assert all((fresh_cache / n).exists() for n in names)


def test_a_cache_folder_nobody_may_write_to_starts_nothing_and_says_nothing(fresh_cache, monkeypatch):
    problem = nlpplan.load_problem(PROBLEMS / "milling_path.toml")
    path_nlp.point_blocks(problem.compiled())
    assert tier_up._later

    def refused(*args, **kwargs):
        raise PermissionError(13, "Permission denied")

    lock = tier_up.lock_path()                          # in the fresh cache folder
    monkeypatch.setattr(tier_up.os, "open", refused)   # the lock file cannot be created
    assert tier_up.start() is None                      # at exit: no traceback, no child
    assert not lock.exists() and not tier_up._children
