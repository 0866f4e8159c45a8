"""
The Jazzy ``main()`` of the package's executables: init, build the node, spin, clean up.

:func:`run_node` is the whole life of one process: ``rclpy.init``, the node, the executor its
``executor_name`` names (:func:`make_executor`), spinning until SIGINT or SIGTERM
(:func:`spin_until_shutdown`), and the clean-up in ``finally`` (Jazzy has no ``with
rclpy.init()``). A bad configuration is one message and exit status
:data:`EXIT_BAD_CONFIGURATION`, never a traceback.

The signals are the process's own (:class:`ShutdownSignals`), not rclpy's: rclpy's handler shuts
the context down from a thread of its own while the main thread may be inside a callback or the
wait, and CI saw one SIGINT in some hundreds end the node with SIGSEGV. Here a signal only asks
the loop to stop; the loop ends within :data:`SPIN_PERIOD_S`, and the executor, the node and the
context are taken down in that order on the main thread.

Before spinning, the objects of the start-up (about 40 000 for the ur5e node: rclpy, the model,
the message layouts) are moved out of the garbage collector's reach (:func:`freeze_start_up`):
a full collection over them took about 20 ms, a stall ten times the 2 ms latency bound at 1 kHz
(docs/benchmarks.md, "Live latency on the default executor").
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
import gc
import signal
import sys
from types import FrameType
from typing import Any

from manip_kinematics.ros.params import ParameterError
import rclpy
from rclpy.executors import Executor, ExternalShutdownException, SingleThreadedExecutor
from rclpy.impl.implementation_singleton import rclpy_implementation as _rclpy
from rclpy.node import Node
from rclpy.signals import SignalHandlerOptions

EXIT_BAD_CONFIGURATION = 2
#: Timeout of each spin_once of the node's loop (s): how soon it notices a shutdown that
#: nothing woke it for.
SPIN_PERIOD_S = 0.1
#: The signals that end the process cleanly (what ``ros2 run``'s Ctrl-C and launch send).
SHUTDOWN_SIGNALS = (signal.SIGINT, signal.SIGTERM)


class ShutdownSignals:
    """
    SIGINT and SIGTERM as a request to stop, seen by the spin loop on the main thread.

    Python runs the handler on the main thread between two bytecodes, so a signal never
    interrupts rclpy or the node halfway; :attr:`received` is the signal that asked, or None.
    """

    def __init__(self) -> None:
        self.received: int | None = None
        self._previous: dict[int, Any] = {}

    def install(self) -> None:
        """Take SIGINT and SIGTERM (rclpy must be initialised without its own handler)."""
        for number in SHUTDOWN_SIGNALS:
            self._previous[number] = signal.signal(number, self._request)

    def restore(self) -> None:
        """Give SIGINT and SIGTERM back the handlers they had before :meth:`install`."""
        for number, previous in self._previous.items():
            signal.signal(number, previous)
        self._previous.clear()

    def _request(self, number: int, frame: FrameType | None) -> None:
        self.received = number

    def requested(self) -> bool:
        """Return whether a signal asked the process to stop."""
        return self.received is not None


def make_executor(name: str, context: Any = None) -> Executor:
    """Return the executor ``name`` names: ``single`` or ``events`` (rclpy's EventsExecutor)."""
    if name == 'events':
        from rclpy.experimental import EventsExecutor

        return EventsExecutor(context=context)
    return SingleThreadedExecutor(context=context)


def spin_until_shutdown(executor: Executor, context: Any = None,
                        stop: Callable[[], bool] = lambda: False) -> None:
    """
    Spin until ``stop()`` is true or the context shuts down.

    Both executors are driven by ``spin_once`` with a timeout, never by ``spin()``: the
    EventsExecutor's ``spin()`` received nothing and used 100 % CPU here (rclpy Jazzy), and the
    SingleThreadedExecutor's ``spin()`` waits without a timeout (with rclpy's signal handler, a
    wait that woke before the context was shut down waited again with nothing left to wake it:
    CI, one SIGTERM in ~40 never ended). With a timeout, a stop is seen within
    :data:`SPIN_PERIOD_S`. A context shut down by someone else while the executor builds its
    wait set raises RCLError ("the given context is not valid"): that, too, is a shutdown.
    """
    try:
        while not stop() and rclpy.ok(context=context):
            executor.spin_once(timeout_sec=SPIN_PERIOD_S)
    except _rclpy.RCLError:
        if rclpy.ok(context=context):
            raise


def freeze_start_up() -> None:
    """
    Collect once, then keep every object alive now out of later collections (``gc.freeze``).

    What start-up built lives as long as the process; the collector's full passes then scan only
    what the spin creates since, so none of them stalls the callbacks for the whole heap.
    """
    gc.collect()
    gc.freeze()


def run_node(
    build: Callable[[], Node],
    args: Sequence[str] | None,
    name: str,
    bad_configuration: tuple[type[BaseException], ...] = (ParameterError,),
) -> int:
    """
    Run the node ``build()`` makes until SIGINT or SIGTERM; return the exit status.

    The executor is the one its ``executor_name`` names (``single`` when it has none). Exit
    status 0, or 2 for a bad configuration (``bad_configuration`` raised by ``build``, or rclpy
    refusing the arguments): one message, no traceback.
    """
    signals = ShutdownSignals()
    signals.install()
    try:
        rclpy.init(args=None if args is None else list(args),
                   signal_handler_options=SignalHandlerOptions.NO)
    except Exception as error:  # e.g. an unreadable --params-file
        signals.restore()
        print(f'{name}: cannot start: {error}', file=sys.stderr)
        return EXIT_BAD_CONFIGURATION
    node: Node | None = None
    executor: Executor | None = None
    status = 0
    try:
        node = build()
        executor = make_executor(str(getattr(node, 'executor_name', 'single')))
        executor.add_node(node)
        freeze_start_up()
        spin_until_shutdown(executor, stop=signals.requested)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except bad_configuration as error:
        rclpy.logging.get_logger(name).error(f'cannot start: {error}')
        status = EXIT_BAD_CONFIGURATION
    finally:
        if executor is not None:
            executor.shutdown()
        if node is not None:
            node.destroy_node()
        rclpy.try_shutdown()
        signals.restore()
    return status
