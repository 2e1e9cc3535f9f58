"""Is a Dask scheduler there? A bounded probe of an address, shared by every Dask client of ours.

``distributed.Client`` bounds its TCP connection attempts by its time-out but
not the handshake that follows: a peer that accepts and stays silent blocks it
indefinitely, and one that answers in another protocol (HTTP, the dashboard)
has its first bytes read as a frame length. :func:`probe_scheduler` runs the
same handshake plus an ``identity`` request in a thread of its own, with an
event loop of its own, under a deadline, and turns any failure into one
:class:`ConnectionError` that names the address, the time-out and what was
found there. Used by :class:`fem.DaskEvaluator` and ``multigrain batch``.

This module imports nothing from multigrain; ``distributed`` is imported on use.
"""
from __future__ import annotations

import asyncio
import socket
import threading

__all__ = ["probe_scheduler"]

#: seconds allowed beyond the time-out for the probe's handshake, so that a refused
#: or unanswered TCP connection reports its own error before the probe gives up
_PROBE_GRACE = 1.0


async def _identity(address: str, timeout: float):
    """Connect with distributed's handshake and ask the server who it is."""
    from distributed.comm import connect

    comm = await connect(address, timeout=timeout)
    try:
        await comm.write({"op": "identity", "reply": True})
        return await comm.read()
    finally:
        comm.abort()


def _tcp_refused(address: str) -> bool:
    """Whether a plain TCP connection to the ``tcp://host:port`` `address` is refused now.

    distributed retries a refused connection until its time-out and may then
    report only the time-out (when the last attempt was cut short by it, as on
    a loaded machine): this one attempt tells "nothing listens" apart.
    """
    scheme, _, rest = address.partition("://")
    host, _, port = rest.rpartition(":")
    if scheme != "tcp" or not port.isdigit():
        return False
    try:
        with socket.create_connection((host.strip("[]"), int(port)), timeout=1.0):
            return False
    except ConnectionRefusedError:
        return True
    except OSError:
        return False


def _unreachable_reason(exc: BaseException, timeout: float, address: str = "") -> str:
    """Why the probe of `address` failed, in the user's terms."""
    from distributed.comm import CommClosedError

    if isinstance(exc, TimeoutError):             # the probe's own deadline
        return (f"it accepts connections but gave no Dask handshake within {timeout:g} s "
                f"(another service on this port, e.g. the Dask dashboard (8787 by default) "
                f"instead of the scheduler (8786), or a stalled scheduler?)")
    if not isinstance(exc, OSError):              # e.g. MemoryError: text read as a frame length
        return (f"it answers, but not in the Dask protocol ({type(exc).__name__}); an HTTP "
                f"server such as the Dask dashboard (port 8787 by default) instead of the "
                f"scheduler (8786)?")
    chain, e = [], exc
    while e is not None and len(chain) < 8:
        chain.append(e)
        e = e.__cause__ or e.__context__
    text = " ".join(str(e) for e in chain)
    if any(isinstance(e, ConnectionRefusedError) for e in chain) or "refused" in text.lower() \
            or (address and _tcp_refused(address)):
        return "nothing listens there (connection refused)"
    if any(isinstance(e, socket.gaierror) for e in chain):
        return f"the host name does not resolve ({text})"
    if isinstance(exc, CommClosedError):
        return f"it closed the connection during the Dask handshake (not a Dask scheduler?): {exc}"
    return f"{type(exc).__name__}: {exc}"


def probe_scheduler(address: str, timeout: float, *, label: str = "") -> None:
    """Raise :class:`ConnectionError` unless a Dask scheduler answers at `address` in time.

    ``distributed.Client`` bounds its TCP connection attempts by its time-out
    but not the handshake that follows: a peer that accepts and stays silent
    blocks it indefinitely, and one that answers in another protocol (HTTP)
    has its first bytes read as a frame length. The probe runs the same
    handshake plus an ``identity`` request in a thread of its own, with an
    event loop of its own, under a deadline; any failure (a ``MemoryError``
    included) becomes one ``ConnectionError`` naming the address and the
    time-out. A probe that outlives its deadline is abandoned (daemon thread).

    Parameters
    ----------
    address : str
        ``tcp://host:port`` (or another scheme distributed connects to).
    timeout : float
        Seconds [s] the connection and the handshake may take.
    label : str
        Text before the time-out in the message (``"connect_timeout="`` names
        the caller's argument).

    Raises
    ------
    ConnectionError
        Nothing listens there, the host does not resolve, the peer is silent
        or not a Dask scheduler (a worker, the dashboard).
    """
    outcome: dict = {}

    def run():
        try:
            outcome["reply"] = asyncio.run(asyncio.wait_for(_identity(address, timeout), timeout + _PROBE_GRACE))
        except Exception as exc:                  # noqa: BLE001 - reported below, in the caller's thread
            outcome["error"] = exc

    thread = threading.Thread(target=run, name=f"dask-probe {address}", daemon=True)
    thread.start()
    thread.join(timeout + _PROBE_GRACE + 5.0)
    head = f"cannot reach the Dask scheduler at {address!r} within {label}{timeout:g} s: "
    if thread.is_alive():
        raise ConnectionError(head + "the connection attempt did not return (abandoned)")
    if "error" in outcome:
        raise ConnectionError(head + _unreachable_reason(outcome["error"], timeout, address)) from None
    reply = outcome.get("reply")
    kind = reply.get("type") if isinstance(reply, dict) else None
    if not (isinstance(kind, str) and kind.endswith("Scheduler")):
        what = f"a Dask {kind}" if isinstance(kind, str) else "a server that is not a Dask scheduler"
        raise ConnectionError(head + f"it is {what}, not a scheduler (a worker's address instead of "
                              f"the scheduler's?)")
