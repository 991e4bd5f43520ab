"""scenes.interrupts.deferred: a signal inside the block is held back, then delivered once."""

import os
import signal

import pytest

from scenes.interrupts import deferred


def test_sigint_inside_is_delivered_after_the_block():
    reached = []
    with pytest.raises(KeyboardInterrupt):
        with deferred():
            os.kill(os.getpid(), signal.SIGINT)
            os.kill(os.getpid(), signal.SIGINT)
            reached.append("end of block")  # not interrupted inside
    assert reached == ["end of block"]
    assert signal.getsignal(signal.SIGINT) is signal.default_int_handler


def test_nested_blocks_deliver_once_at_the_outer_end():
    calls = []
    old = signal.signal(signal.SIGTERM, lambda s, f: calls.append(s))
    try:
        with deferred():
            with deferred():
                os.kill(os.getpid(), signal.SIGTERM)
            assert calls == []  # the inner end does not deliver
        assert calls == [signal.SIGTERM]
    finally:
        signal.signal(signal.SIGTERM, old)


def test_no_signal_no_effect():
    with deferred():
        x = 1
    assert x == 1 and signal.getsignal(signal.SIGINT) is signal.default_int_handler
