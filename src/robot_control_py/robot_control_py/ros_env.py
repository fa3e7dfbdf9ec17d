"""Process environment for anything that touches ROS: localhost-only DDS by default."""

import os
import signal
import sys

from robot_control_py import names


def localhost_only(env=None):
    """Return ``env`` (default: a copy of os.environ) with localhost-only discovery.

    A value the user set for ``ROS_AUTOMATIC_DISCOVERY_RANGE`` is kept.

    Parameters
    ----------
    env : dict, optional
        Environment to complete; modified in place when given.

    Returns
    -------
    dict
    """
    env = dict(os.environ) if env is None else env
    env.setdefault(names.DISCOVERY_ENV, names.DISCOVERY_DEFAULT)
    return env


def apply_localhost_only():
    """Set localhost-only discovery in this process (before rclpy.init)."""
    localhost_only(os.environ)


def try_shutdown(context=None):
    """``rclpy.try_shutdown``, quiet when SIGINT shut the context down at the same moment.

    rclpy's signal handler shuts the default context down from its own thread; when that
    lands between ``try_shutdown``'s check and its call, rclpy raises RCLError
    ('rcl_shutdown already called'; ros2/rclpy#1352, fixed upstream by #1353 but still seen
    in the Jazzy wheels' rclpy 7.1). That is a normal exit, not an error.
    """
    import rclpy
    try:
        rclpy.try_shutdown(context=context)
    except Exception:                               # noqa: B902 - RCLError is private
        if rclpy.ok(context=context):
            raise


class _SigintRecorder:
    """Installed before ``rclpy.init``, whose C handler calls it after its own: true once
    SIGINT arrived.

    Before rclpy handles signals it raises KeyboardInterrupt (Python's default). Once
    ``handled_by_rclpy`` is set it only records: rclpy's handler shuts the context down and
    the executor leaves its spin with ExternalShutdownException at a safe point, as on
    SIGTERM. A KeyboardInterrupt raised anywhere instead lands inside rclpy's message
    conversion (pybind11 turns it into RuntimeError) or half-way through a Task's
    construction (whose ``__del__`` then prints a traceback).
    """

    def __init__(self):
        self.got = False
        self.handled_by_rclpy = False
        self.previous = signal.getsignal(signal.SIGINT)
        try:
            signal.signal(signal.SIGINT, self)
        except ValueError:                          # not the main thread: nothing to chain
            self.previous = None

    def __call__(self, signum, frame):
        self.got = True
        if self.handled_by_rclpy:
            return
        if callable(self.previous):
            self.previous(signum, frame)
        else:
            raise KeyboardInterrupt

    def __bool__(self):
        return self.got

    def restore(self):
        if self.previous is not None and signal.getsignal(signal.SIGINT) is self:
            signal.signal(signal.SIGINT, self.previous)


def run(factory, args=None, name=None, executor=None):
    """The ``main()`` of every node executable: one exit convention.

    Applies the network default (localhost-only unless ``ROS_AUTOMATIC_DISCOVERY_RANGE`` is
    set), initialises rclpy, builds the node and spins it until SIGINT or SIGTERM.

    Parameters
    ----------
    factory : callable
        ``factory() -> rclpy.node.Node`` (a node class).
    args : list of str, optional
        Command line (default ``sys.argv``).
    name : str, optional
        Label of the one-line error (default: the factory's name).
    executor : callable, optional
        ``executor() -> rclpy.executors.Executor`` (default ``executor.LoopExecutor``).

    Returns
    -------
    int
        0 on a normal exit, SIGINT or SIGTERM; 1 when the node could not start: a bad command
        line or a refused start-up parameter, reported in one line on stderr, no traceback;
        else the node's ``exit_code`` attribute when it shut itself down for a reason.
    """
    import rclpy
    from rclpy.exceptions import ParameterException
    from rclpy.executors import ExternalShutdownException
    from robot_control_py.executor import LoopExecutor
    label = name or getattr(factory, '__name__', 'node')
    apply_localhost_only()
    interrupted = _SigintRecorder()
    try:
        rclpy.init(args=args)
    except RuntimeError as exc:          # RCLError, UnknownROSArgsError: bad --ros-args
        print(f'[{label}] bad command line: {exc}', file=sys.stderr, flush=True)
        interrupted.restore()
        return 1
    interrupted.handled_by_rclpy = True
    node = None
    try:
        # The executor first: a signal that lands once the node is on the graph then finds
        # it whole (one built on a shut-down context fails half-made and rclpy prints that).
        spinner = (executor or LoopExecutor)()
        try:
            node = factory()
        except (ValueError, TypeError, ParameterException) as exc:
            if interrupted or not rclpy.ok():
                return 0                # SIGINT or SIGTERM while the node was being built
            print(f'[{label}] cannot start: {exc}', file=sys.stderr, flush=True)
            return 1
        spinner.add_node(node)
        spinner.spin()
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except Exception:                                # noqa: B902
        # SIGINT or SIGTERM shuts the context down under a spinning executor or a node
        # being built; rclpy then sometimes raises RCLError ('context is not valid')
        # instead of ExternalShutdownException: a normal exit, not a crash.
        if rclpy.ok() and not interrupted:
            raise
    finally:
        if node is not None:
            try:
                node.destroy_node()
            except Exception:                        # noqa: B902 - the context is gone
                if rclpy.ok():
                    raise
        try_shutdown()
        interrupted.restore()
    return getattr(node, 'exit_code', 0)
