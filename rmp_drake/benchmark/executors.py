"""Where the benchmark's trials run: the local process pool and a Ray cluster's address.

The pool's workers watch the process that started them and exit once it is gone, so
a killed run (SIGKILL included, which leaves no chance to shut the pool down) leaves no
idle worker behind (each holds a Drake scene and controllers, ~220 MB).

A Ray address is checked before the run writes anything: its form (``HOST:PORT``, or
``ray://HOST:PORT`` for the Ray client), then a TCP connection to it with a time-out
(:data:`RAY_CONNECT_TIMEOUT`); and Ray's own connection attempts are bounded in number
(:data:`RAY_CONNECT_ATTEMPTS`), so a wrong address ends in one line, not a wait of
minutes.
"""

from __future__ import annotations

import ipaddress
import os
import re
import socket
import threading
import time
from concurrent.futures import ProcessPoolExecutor
from multiprocessing import get_context

__all__ = [
    "MAX_WORKERS_PER_CORE",
    "PARENT_POLL_PERIOD",
    "RAY_CONNECT_ATTEMPTS",
    "RAY_CONNECT_TIMEOUT",
    "ExecutorError",
    "check_ray_address",
    "check_workers",
    "parse_ray_address",
    "process_pool",
    "watch_parent",
]

#: Most parallel trials per local core: each worker holds ~220 MB; beyond a few per core
#: they only wait for a core and use memory.
MAX_WORKERS_PER_CORE = 4
#: How often (s) a pool worker checks that the process that started it is alive.
PARENT_POLL_PERIOD = 0.5
#: Time-out (s) of the TCP connection that checks a Ray address before the run.
RAY_CONNECT_TIMEOUT = 5.0
#: Ray's connection attempts to the cluster's GCS (its ``RAY_gcs_server_port_wait_time_s``;
#: Ray's default is 20): an address that accepts TCP connections but is no Ray cluster
#: then fails after one attempt, ~40 s of Ray's own time-outs, instead of ~14 minutes.
RAY_CONNECT_ATTEMPTS = 1

_HOST = re.compile(r"^[A-Za-z0-9]([A-Za-z0-9.-]{0,251}[A-Za-z0-9])?$")


class ExecutorError(ValueError):
    """A bad ``--workers`` or ``--ray-address`` (one line naming the option)."""


def _watch(parent: int) -> None:
    while os.getppid() == parent:
        time.sleep(PARENT_POLL_PERIOD)
    os._exit(1)  # the run is gone: nobody will collect this worker's results


def watch_parent(parent: int) -> None:
    """A pool worker's initializer: exits the worker once its parent process ``parent``
    is gone (the worker is then re-parented, so its parent id changes)."""
    threading.Thread(target=_watch, args=(parent,), name="watch-parent", daemon=True).start()


def process_pool(workers: int) -> ProcessPoolExecutor:
    """A pool of ``workers`` spawned processes (no forked Drake state) that exit when this
    process dies (:func:`watch_parent`)."""
    return ProcessPoolExecutor(
        max_workers=workers,
        mp_context=get_context("spawn"),
        initializer=watch_parent,
        initargs=(os.getpid(),),
    )


def check_workers(workers: int | None, executor: str, ray_address: str | None) -> None:
    """``--workers``: at least 1; for local workers (a pool, or a local Ray) at most
    :data:`MAX_WORKERS_PER_CORE` per core.

    Raises:
        ExecutorError: naming ``--workers`` and its range.
    """
    if workers is None:
        return
    if workers < 1:
        raise ExecutorError(f"--workers {workers}: must be at least 1")
    cores = os.cpu_count() or 1
    limit = MAX_WORKERS_PER_CORE * cores
    if workers > limit and not (executor == "ray" and ray_address):
        raise ExecutorError(
            f"--workers {workers}: at most {limit} ({MAX_WORKERS_PER_CORE} per core,"
            f" {cores} cores here)"
        )


def parse_ray_address(address: str) -> tuple[str, str, int]:
    """``HOST:PORT`` or ``ray://HOST:PORT`` → ``(scheme, host, port)`` (``scheme`` is
    ``""`` or ``"ray://"``; an IPv6 host is written ``[::1]``).

    Raises:
        ExecutorError: naming ``--ray-address`` and the accepted forms.
    """
    form = (
        f"--ray-address {address[:80]!r}: expected HOST:PORT (a cluster's GCS, e.g."
        " 10.0.0.5:6379) or ray://HOST:PORT (the Ray client), PORT in 1-65535"
    )
    scheme = "ray://" if address.startswith("ray://") else ""
    rest = address[len(scheme) :]
    host, sep, port_text = rest.rpartition(":")
    if not sep or not port_text.isdigit() or not 1 <= int(port_text) <= 65535:
        raise ExecutorError(form)
    if host.startswith("[") and host.endswith("]"):
        try:
            ipaddress.IPv6Address(host[1:-1])
        except ValueError:
            raise ExecutorError(form) from None
        host = host[1:-1]
    elif not _HOST.match(host):
        raise ExecutorError(form)
    return scheme, host, int(port_text)


def _local_address(host: str) -> str:
    """The host Ray connects to: a loopback name means this node's own address."""
    if host not in ("localhost", "127.0.0.1", "::1"):
        return host
    try:  # the address this node reaches the network from (no packet is sent)
        with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as probe:
            probe.connect(("8.8.8.8", 80))
            return probe.getsockname()[0]
    except OSError:
        return host


def check_ray_address(address: str, timeout: float = RAY_CONNECT_TIMEOUT) -> None:
    """Checks a Ray address before anything is written: its form, then that something
    accepts a TCP connection there within ``timeout`` seconds; and bounds Ray's own
    connection attempts (:data:`RAY_CONNECT_ATTEMPTS`) for the ``ray.init`` that follows.

    Args:
        address: The ``--ray-address`` value.
        timeout: Seconds to wait for the connection.

    Raises:
        ExecutorError: one line naming ``--ray-address``: a malformed address, or no
            connection (refused, unreachable, unknown host, timed out).
    """
    scheme, host, port = parse_ray_address(address)
    # Ray reads these when it is imported and when it connects; an explicit setting wins.
    os.environ.setdefault("RAY_gcs_server_port_wait_time_s", str(RAY_CONNECT_ATTEMPTS))
    target = host if scheme else _local_address(host)  # as ray.init resolves it
    try:
        with socket.create_connection((target, port), timeout=timeout):
            pass
    except TimeoutError:
        raise ExecutorError(
            f"--ray-address {address!r}: no answer from {target}:{port} within {timeout:g} s"
        ) from None
    except OSError as e:
        why = e.strerror or type(e).__name__
        if isinstance(e, socket.gaierror):
            why = f"unknown host ({why})"
        raise ExecutorError(
            f"--ray-address {address!r}: cannot connect to {target}:{port}: {why}"
        ) from None
