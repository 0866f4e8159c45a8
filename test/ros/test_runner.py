"""
The executables' ``main()``: the process's own SIGINT and SIGTERM, and the spin loop they stop.

The whole process (start, outputs, a signal, exit status 0) is in test_node_executor.py.
"""

from __future__ import annotations

import os
import signal

from manip_kinematics.ros.runner import ShutdownSignals, spin_until_shutdown
import pytest
import rclpy

#: spin_once calls the loop makes before the stop asked for in the test says stop.
SPINS_BEFORE_STOP = 3


@pytest.mark.parametrize('number', [signal.SIGINT, signal.SIGTERM], ids=['SIGINT', 'SIGTERM'])
def test_a_signal_asks_to_stop_and_the_previous_handler_is_given_back(number):
    before = signal.getsignal(number)
    signals = ShutdownSignals()
    signals.install()
    try:
        assert not signals.requested()
        os.kill(os.getpid(), number)  # Python runs the handler before the next bytecode
        assert signals.requested()
        assert signals.received == number
    finally:
        signals.restore()
    assert signal.getsignal(number) is before


def test_the_spin_loop_ends_when_asked_with_the_context_still_up(ros):
    asked = []

    def stop() -> bool:
        asked.append(True)
        return len(asked) > SPINS_BEFORE_STOP

    spin_until_shutdown(ros.executor, ros.context, stop=stop)
    assert len(asked) == SPINS_BEFORE_STOP + 1
    assert rclpy.ok(context=ros.context)


def test_the_spin_loop_ends_when_the_context_shuts_down(ros):
    asked = []

    def stop() -> bool:  # never asks; shuts the context down on its second look
        asked.append(True)
        if len(asked) == 2:
            ros.context.try_shutdown()
        return False

    spin_until_shutdown(ros.executor, ros.context, stop=stop)
    assert not rclpy.ok(context=ros.context)
