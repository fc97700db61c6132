"""For tests that press Ctrl-C on a child process."""

from __future__ import annotations

import signal


def default_sigint() -> None:
    """``preexec_fn`` that gives the child the default SIGINT disposition: a shell that runs the
    suite in the background without job control starts it with SIGINT ignored, the child inherits
    that, and Python then never turns Ctrl-C into KeyboardInterrupt."""
    signal.signal(signal.SIGINT, signal.SIG_DFL)
