"""The node spawner: one interpreter imports the built-in nodes' code once, then forks
the master and each leg from it. Eight cold starts cost ~0.4 s of CPU each (numpy, the
firmware, the scenario code: `python -X importtime -m mrowa.cluster.leg_node`); a fork
costs a few milliseconds. Each forked node is a process of its own, as before: its own
memory, its own link to the world, its own pid in its HELLO.

`python -m mrowa.cluster.spawner --config-fd N --report-fd R --link-fds master=FD,1=FD,...`
(the launcher's descriptors, as it passes them to an exec'd node). Each node runs its
own main with `--config-fd N --link-fd FD` (and `--leg K`), with the command line an
exec'd node would have (`python -m mrowa.cluster.leg_node --leg 3 ...`: ps, `pgrep -f
leg_node`), named `mrowa-master` or `mrowa-leg3` (its comm: `ps -o pid,comm`, `pgrep
mrowa-leg3`) and with MROWA_NODE set to its name ("master", "leg 3").

On R the spawner reports, one line each:

    spawned NAME PID      when the node is forked (NAME "master" or "leg K")
    exit PID CODE CPU_S   when it is reaped: its exit code (negative: the signal that
                          ended it) and its user + system CPU seconds
    done CPU_S            at the end: the spawner's own CPU seconds, the start-up the
                          nodes share (its exit status's would hold theirs too)

and it exits once it has reaped every node."""

from __future__ import annotations

import argparse
import atexit
import ctypes
import os
import resource
import signal
import sys
import traceback

import setproctitle

from mrowa.cluster import leg_node, master_node

PR_SET_NAME = 15                  # prctl(2): the calling thread's name, at most 15 bytes


def _set_comm(name: str) -> None:
    try:
        ctypes.CDLL(None, use_errno=True).prctl(PR_SET_NAME, name.encode()[:15], 0, 0, 0)
    except (OSError, AttributeError):
        pass                       # a name for ps only: no prctl, no name


def _links(text: str) -> dict[str, int]:
    """`master=FD,1=FD,...` -> {"master": FD, "leg 1": FD, ...}"""
    out = {}
    for item in text.split(","):
        who, _, fd = item.partition("=")
        name = "master" if who == "master" else f"leg {int(who)}"
        out[name] = int(fd)
    return out


def _node_argv(name: str, config_fd: int, link_fd: int) -> tuple[str, list[str]]:
    """(module, arguments): the node's main as `python -m module arguments` would run it."""
    link = ["--config-fd", str(config_fd), "--link-fd", str(link_fd)]
    if name == "master":
        return "mrowa.cluster.master_node", link
    return "mrowa.cluster.leg_node", ["--leg", name.split()[1], *link]


def _node_main(module: str, argv: list[str]) -> int:
    main = master_node.main if module == "mrowa.cluster.master_node" else leg_node.main
    return main(argv)


def _child(name: str, config_fd: int, link_fd: int, report_fd: int, others: list[int]) -> None:
    """In the forked node: only its own link, then its main, then out (never back into
    the spawner's loop)."""
    code = 1
    try:
        os.close(report_fd)
        for fd in others:
            os.close(fd)
        module, argv = _node_argv(name, config_fd, link_fd)
        # its command line as if exec'd (ps, top, `pgrep -f leg_node`), not the
        # spawner's; then its comm, which setproctitle sets from the title
        setproctitle.setproctitle(" ".join([sys.executable, "-m", module, *argv]))
        _set_comm("mrowa-" + name.replace(" ", ""))
        signal.signal(signal.SIGINT, signal.SIG_IGN)      # the launcher owns Ctrl-C
        code = _node_main(module, argv)
    except SystemExit as e:                              # bad options: exit 2, said
        code = e.code if isinstance(e.code, int) else 1
    except BaseException:
        traceback.print_exc()
    finally:
        try:
            atexit._run_exitfuncs()      # what an interpreter's exit runs (importlog's list)
            sys.stdout.flush()
            sys.stderr.flush()
        finally:
            os._exit(code)


def _warm(config_fd: int) -> None:
    """What every node does first, done once before the forks: read the run options
    (the schema's validator and its imports) and build the run's parts from them (the
    scenario's files and the caches they fill). It saves each node ~60 ms of CPU.
    Only a warm-up: each node still reads and checks the options itself, and reports
    what is wrong with them (exit 2), so nothing here may end the spawner."""
    from mrowa.cluster import runsetup
    from mrowa.cluster.options import RunOptions
    try:
        runsetup.build(RunOptions.read_fd(config_fd))
    except Exception:             # noqa: BLE001 -- the nodes report it, each in its words
        pass


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="mrowa.cluster.spawner")
    p.add_argument("--config-fd", type=int, required=True)
    p.add_argument("--report-fd", type=int, required=True)
    p.add_argument("--link-fds", required=True)
    args = p.parse_args(argv)
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    links = _links(args.link_fds)
    report = os.fdopen(args.report_fd, "w", buffering=1)

    def say(line: str) -> None:
        try:
            report.write(line + "\n")
        except OSError:
            pass                   # the launcher is gone: reap the nodes all the same

    _warm(args.config_fd)
    children = set()
    for name, fd in links.items():
        os.environ["MROWA_NODE"] = name
        pid = os.fork()
        if pid == 0:
            _child(name, args.config_fd, fd, args.report_fd, [f for f in links.values() if f != fd])
        children.add(pid)
        say(f"spawned {name} {pid}")
    os.environ.pop("MROWA_NODE", None)
    for fd in links.values():          # the nodes hold their links now
        os.close(fd)
    os.close(args.config_fd)
    while children:
        pid, status, usage = os.wait4(-1, 0)
        if pid in children:
            children.discard(pid)
            say(f"exit {pid} {os.waitstatus_to_exitcode(status)} "
                f"{usage.ru_utime + usage.ru_stime:.6f}")
    # its own CPU (the nodes' shared start-up): its exit status's would count the nodes
    # it reaped as well
    me = resource.getrusage(resource.RUSAGE_SELF)
    say(f"done {me.ru_utime + me.ru_stime:.6f}")
    try:
        report.close()
    except OSError:
        pass
    return 0


if __name__ == "__main__":
    sys.exit(main())
