"""Starting the viser server on exactly the port asked for.

viser quietly moves on to the next free port when the requested one is taken, which would leave
the user's browser pointed at nothing (or at another workbench); the workbench refuses instead, with
an error naming the port.
"""

from __future__ import annotations

import errno
import socket

import viser


class PortInUseError(RuntimeError):
    pass


def _check_free(host: str, port: int) -> None:
    with socket.socket(socket.AF_INET6 if ":" in host else socket.AF_INET, socket.SOCK_STREAM) as sock:
        # SO_REUSEADDR as the server itself will use: a port in TIME_WAIT is free, a listener is not.
        sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        try:
            sock.bind((host, port))
        except OSError as e:
            if e.errno == errno.EADDRINUSE:
                raise PortInUseError(
                    f"port {port} on {host} is already in use (another workbench?); "
                    f"stop it or choose another port with --port"
                ) from None
            raise PortInUseError(f"cannot listen on {host}:{port}: {e.strerror}") from None


def start_server(host: str, port: int) -> viser.ViserServer:
    """A running viser server on ``host:port`` (port 0: any free port)."""
    if port:
        _check_free(host, port)
    server = viser.ViserServer(host=host, port=port, verbose=False)
    if port and server.get_port() != port:  # taken between the check and the bind
        bound = server.get_port()
        server.stop()
        raise PortInUseError(f"port {port} on {host} is already in use (viser fell back to {bound}); choose another")
    return server
