"""Start-up and shutdown of a node process: run, start-up errors, teardown."""

from __future__ import annotations

import faulthandler
import os
import sys
import threading
import time
from collections.abc import Callable, Sequence

import rclpy
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.node import Node

EXIT_STARTUP_ERROR = 2


# How long a node that cannot start waits for a /rosout listener to match, and
# then for its error to be delivered, before the process ends (s).
ROSOUT_LINGER_S = 1.0


ROSOUT_DELIVERY_S = 0.3


# Longer than a healthy teardown takes here (well under 1 s), shorter than a
# launch system's wait before it escalates to SIGTERM/SIGKILL (5 s each).
TEARDOWN_TIMEOUT_S = 4.0


class StartupError(RuntimeError):
    """A configuration problem found at start-up; the message says what to fix."""


def run(node_factory: Callable[[], Node | Sequence[Node]], args: list[str] | None = None) -> int:
    """Initialise rclpy, build the node(s), spin until SIGINT/SIGTERM, shut down cleanly.

    ``node_factory`` returns one node or several that share this process
    (``graph_node``); several spin on one executor, except those whose
    ``spins_alone`` attribute is true (a bag player that sleeps for accurate
    timing, a recorder writing to disk), which get an executor thread each.
    Returns the process exit code: 0 after a normal or signalled shutdown,
    :data:`EXIT_STARTUP_ERROR` when a node raised :class:`StartupError`.
    A node that holds resources (an open bag) releases them in ``close()``,
    which is called, in the order the nodes were built, before any is destroyed.
    """
    rclpy.init(args=args if args is not None else sys.argv)
    try:
        # Made before any node joins the graph, which is when supervisors start
        # sending signals: a SIGTERM that shuts the context down while an executor
        # is being built leaves a half-built one whose finaliser prints a traceback.
        # rclpy's global executor is shut down by the context's own shutdown, in the
        # thread that shuts the context down, never beside it.
        executor = rclpy.get_global_executor()
        built = node_factory()
    except StartupError as exc:
        _log_startup_error(exc)
        rclpy.try_shutdown()
        return EXIT_STARTUP_ERROR
    except (KeyboardInterrupt, ExternalShutdownException):
        # Asked to stop while still starting up: a normal stop, not a failure.
        rclpy.try_shutdown()
        return 0
    except Exception:
        # SIGTERM shuts the context down under a constructor still calling rcl,
        # which then fails: also a stop during start-up. Anything else is a bug.
        if not rclpy.ok():
            return 0
        raise
    nodes = [built] if isinstance(built, Node) else list(built)
    code = 0
    try:
        code = _spin(nodes, executor)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except SystemExit as exc:  # a node that finishes its job (a player at the end of a bag)
        code = int(exc.code or 0)
    except Exception:
        # rclpy's signal handler shuts the context down from another thread; one
        # that lands between two waits makes the executor's next wait set fail
        # ("the given context is not valid", a known rclpy race): a normal stop.
        if rclpy.ok():
            raise
    finally:
        for node in nodes:
            close = getattr(node, "close", None)
            if callable(close):
                close()
        watchdog = threading.Timer(TEARDOWN_TIMEOUT_S, _abandon_teardown, args=(code,))
        watchdog.daemon = True
        watchdog.start()
        # A native call that hangs holding the GIL starves the timer thread;
        # faulthandler's own thread still dumps the stacks and exits (code 1).
        faulthandler.dump_traceback_later(2 * TEARDOWN_TIMEOUT_S, exit=True)
        for node in nodes:
            node.destroy_node()
        rclpy.try_shutdown()
        faulthandler.cancel_dump_traceback_later()
        watchdog.cancel()
    return code


def _spin(nodes: list[Node], executor: SingleThreadedExecutor) -> int:
    """Spin ``nodes`` on ``executor`` until shutdown; a node ending its job raises SystemExit.

    Of several nodes, each whose ``spins_alone`` is true gets an executor thread of its own.
    """
    alone = [n for n in nodes if len(nodes) > 1 and getattr(n, "spins_alone", False)]
    shared = [n for n in nodes if n not in alone]
    executors = [SingleThreadedExecutor() for _ in alone]
    threads = [
        threading.Thread(target=_spin_alone, args=(n, ex), name=f"spin_{n.get_name()}")
        for n, ex in zip(alone, executors, strict=True)
    ]
    for thread in threads:
        thread.start()
    for node in shared:
        executor.add_node(node)
    try:
        executor.spin()
    finally:
        # Executor threads must end before the nodes are destroyed under them.
        for ex in executors:
            ex.shutdown(timeout_sec=TEARDOWN_TIMEOUT_S)
        for thread in threads:
            thread.join(timeout=TEARDOWN_TIMEOUT_S)
        for node in shared:
            executor.remove_node(node)
    return 0


def _spin_alone(node: Node, executor: SingleThreadedExecutor) -> None:
    """One node on its own executor thread; its SystemExit (end of its job) is handed to it."""
    executor.add_node(node)
    try:
        executor.spin()
    except SystemExit as exc:
        finished = getattr(node, "finished", None)
        if callable(finished):
            finished(int(exc.code or 0))
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except Exception:
        if rclpy.ok():
            raise


def _abandon_teardown(code: int) -> None:
    """Exit a node whose middleware teardown hangs, after everything it owns is closed.

    Destroying DDS entities can block (a reliable writer waiting on a reader
    that vanished in the same instant); a supervisor would then have to kill the
    node. Its own work is done by now, so it leaves with its exit code and a
    stack dump that shows where the middleware was stuck.
    """
    print(
        f"[WARN] middleware teardown did not finish within {TEARDOWN_TIMEOUT_S:.0f} s; "
        "exiting without it (everything the node owns is closed). Stacks:",
        file=sys.stderr,
        flush=True,
    )
    faulthandler.dump_traceback(all_threads=True)
    sys.stdout.flush()
    os._exit(code)


def _log_startup_error(exc: StartupError) -> None:
    """Log ``exc`` through the logger of the node that raised it, so that it reaches
    ``/rosout`` (rqt_console, a lab's log recorder) as well as the console.

    The node is the innermost ``self`` of the traceback that is a Node: it was
    being built, and its rcl node (with its /rosout publisher) still exists.
    """
    tb, node = exc.__traceback__, None
    while tb is not None:
        candidate = tb.tb_frame.f_locals.get("self")
        node = candidate if isinstance(candidate, Node) else node
        tb = tb.tb_next
    if node is None:
        print(f"[ERROR] {exc}", file=sys.stderr)
        return
    node.get_logger().error(str(exc))
    # /rosout is reliable and transient-local: a listener that matches before this
    # process ends still gets the message, one that matches after does not.
    deadline = time.monotonic() + ROSOUT_LINGER_S
    try:
        while not node.count_subscribers("/rosout") and time.monotonic() < deadline:
            time.sleep(0.05)
        if node.count_subscribers("/rosout"):
            time.sleep(ROSOUT_DELIVERY_S)
    except KeyboardInterrupt:
        pass  # asked to stop: the error is logged, the exit code still says it
