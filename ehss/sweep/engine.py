"""The cases as ``dask.distributed`` tasks, a batch of cases per task.

By default on a :class:`~dask.distributed.LocalCluster` of this machine: one worker process
per core (``workers``), one thread each (a case's set-up and figures are Python, under the GIL);
with ``scheduler`` on the existing cluster at that address, which is left as it was. Every
worker imports ehss, loads the C loop once (:mod:`ehss.sweep.cases`) and runs its batches.

Batch size (:func:`batch_size`): a case of a three-period sine (both compensator settings)
costs about 45 ms in the C loop (docs/sweep.md), a Dask task a few milliseconds to schedule,
so even one case per task would keep the overhead to several per cent; the batches are
made larger to keep the number of tasks and result files small: about four batches per worker
(so that the workers finish together and the progress bar moves), at most :data:`BATCH_MAX`
cases (an interrupted sweep loses at most one batch per worker).

A worker that dies (its process killed, or crashed) has its batch run again on another, as
Dask does; a batch that kills every worker that tries it (Dask's ``allowed-failures``) ends the
sweep with a line naming its cases, the finished batches kept for ``--resume``.
"""

from __future__ import annotations

import logging
import math
import socket
import struct
import threading
import time
from typing import Any, Callable, Iterator, Sequence

from ehss.config.errors import EhssError

from .cases import Job, run_batch
from .spec import Value

BATCH_MAX = 25
BATCHES_PER_WORKER = 4
CONNECT_TIMEOUT_S = 10.0        # to reach a scheduler and hear its handshake
RECEIVE_TIMEOUT_S = 60.0        # Dask's TCP timeout: a peer silent this long is lost
HANDSHAKE_BYTES_MAX = 64 << 10  # a Dask handshake is some 60 bytes
SCHEMES = ("tcp", "tls", "ws", "wss", "inproc", "ucx")

Batch = list[tuple[int, dict[str, Value]]]


def batch_size(n_cases: int, workers: int) -> int:
    return max(1, min(BATCH_MAX, math.ceil(n_cases / (BATCHES_PER_WORKER * max(1, workers)))))


def batches(cases: Sequence[tuple[int, dict[str, Value]]], size: int) -> list[Batch]:
    return [list(cases[i:i + size]) for i in range(0, len(cases), size)]


def _bad(address: str, why: str) -> EhssError:
    return EhssError(f"--scheduler {address}: {why}")


def _recv_exact(sock: socket.socket, n: int, deadline: float) -> bytes:
    data = b""
    while len(data) < n:
        sock.settimeout(max(0.01, deadline - time.monotonic()))
        block = sock.recv(min(n - len(data), 1 << 16))
        if not block:
            raise ConnectionError("closed the connection")
        data += block
    return data


def _probe_tcp(address: str, host: str, port: int, timeout_s: float) -> None:
    """A Dask handshake heard from ``host:port`` within ``timeout_s``, read with a bound on
    its size; one line otherwise."""
    import msgpack
    from distributed.protocol.utils import unpack_frames

    deadline = time.monotonic() + timeout_s
    try:
        with socket.create_connection((host, port), timeout=timeout_s) as sock:
            (n,) = struct.unpack("Q", _recv_exact(sock, 8, deadline))
            if not 0 < n <= HANDSHAKE_BYTES_MAX:
                raise _bad(address, f"does not answer as a Dask scheduler (it announced a "
                           f"first message of {n} bytes; a handshake is at most "
                           f"{HANDSHAKE_BYTES_MAX})")
            frames, _ = unpack_frames(_recv_exact(sock, n, deadline), partial=True)
            hello = msgpack.loads(bytes(frames[0]))
    except TimeoutError:
        raise _bad(address, f"no Dask handshake within {timeout_s:g} s (a silent port, or "
                   "not a Dask scheduler)") from None
    except OSError as e:
        raise _bad(address, f"cannot connect: {e.strerror or e}") from None
    except EhssError:
        raise
    except Exception:  # noqa: BLE001 - whatever junk makes the frame parser or msgpack raise
        raise _bad(address, "does not answer as a Dask scheduler (its first message is not "
                   "a Dask handshake)") from None
    if not (isinstance(hello, dict) and "python" in hello):
        raise _bad(address, "does not answer as a Dask scheduler (its first message is not "
                   "a Dask handshake)")


def _reachable(address: str, host: str, port: int, timeout_s: float) -> None:
    try:
        socket.create_connection((host, port), timeout=timeout_s).close()
    except TimeoutError:
        raise _bad(address, f"cannot connect within {timeout_s:g} s") from None
    except OSError as e:
        raise _bad(address, f"cannot connect: {e.strerror or e}") from None


def _security(address: str, scheme: str) -> Any:
    """The client's TLS settings from Dask's configuration (tls/wss); one line without them."""
    from distributed import Security
    sec = Security()
    if sec.get_connection_args("client").get("ssl_context") is None:
        raise _bad(address, f"{scheme}:// needs the TLS files in Dask's configuration "
                   "(distributed.comm.tls.ca-file, .client.cert and .client.key, or "
                   "DASK_DISTRIBUTED__COMM__TLS__CA_FILE, ...); allowed: that, or tcp://")
    return sec


def _checked_address(address: str) -> tuple[str, str, int]:
    """(scheme, host, port) of a scheduler address, each form checked; one line otherwise."""
    from distributed.comm.addressing import parse_address, parse_host_port
    try:
        scheme, loc = parse_address(address)
    except (ValueError, TypeError) as e:
        raise _bad(address, f"not an address: {e}; allowed: tcp://HOST:PORT") from None
    if scheme not in SCHEMES:
        raise _bad(address, f"unknown scheme {scheme!r}; allowed: "
                   + ", ".join(f"{s}://" for s in SCHEMES))
    if scheme == "inproc":
        return scheme, loc, 0
    try:
        host, port = parse_host_port(loc, 8786)
    except (ValueError, TypeError) as e:
        raise _bad(address, f"not an address: {e}; allowed: {scheme}://HOST:PORT") from None
    if not host or not 0 < int(port) < 65536:
        raise _bad(address, f"not an address; allowed: {scheme}://HOST:PORT (port 1..65535)")
    return scheme, host, int(port)


def _bounded_client(address: str, timeout_s: float, **kw: Any) -> Any:
    """``Client(address)`` made in a thread and waited for at most ``timeout_s`` (plus a
    second for its own timeout to fire)."""
    from dask.distributed import Client
    result: dict[str, Any] = {}

    def make() -> None:
        try:
            result["client"] = Client(address, timeout=f"{timeout_s}s", **kw)
        except BaseException as e:   # noqa: BLE001 - handed to the caller
            result["error"] = e

    th = threading.Thread(target=make, daemon=True, name="ehss-sweep-connect")
    th.start()
    th.join(timeout_s + 1.0)
    if th.is_alive():
        raise _bad(address, f"no answer within {timeout_s:g} s")
    e = result.get("error")
    if e is not None:
        detail = str(e).splitlines()[0][:200] if str(e) else type(e).__name__
        raise _bad(address, f"cannot connect: {detail}") from None
    return result["client"]


def connect(scheduler: str | None, workers: int) -> Any:
    """A Dask client: of the cluster at ``scheduler`` (checked and reached within
    :data:`CONNECT_TIMEOUT_S`, see the module docstring), or of a new local cluster."""
    import dask
    from dask.distributed import Client, LocalCluster
    dask.config.set({"distributed.comm.timeouts.tcp": f"{RECEIVE_TIMEOUT_S}s",
                     "distributed.comm.timeouts.connect": f"{CONNECT_TIMEOUT_S}s"})
    if not scheduler:
        cluster = LocalCluster(n_workers=workers, threads_per_worker=1, processes=True,
                               dashboard_address=None, silence_logs=logging.ERROR)
        return Client(cluster)
    scheme, host, port = _checked_address(scheduler)
    kw: dict[str, Any] = {}
    if scheme == "inproc":
        from distributed.comm.inproc import global_manager
        try:
            listener = global_manager.get_listener_for(host)
        except (ValueError, TypeError):
            listener = None
        if listener is None:
            raise _bad(scheduler, "no scheduler of this process listens there (inproc:// "
                       "reaches only a scheduler inside the same process); allowed: tcp://")
    elif scheme == "ucx":
        try:
            import ucxx  # type: ignore[import-not-found]  # noqa: F401
        except ImportError:
            raise _bad(scheduler, "ucx:// needs UCX for Python (the ucxx package), which is "
                       "not installed; allowed: tcp://, or install ucxx") from None
        _reachable(scheduler, host, port, CONNECT_TIMEOUT_S)
    elif scheme == "tcp":
        _probe_tcp(scheduler, host, port, CONNECT_TIMEOUT_S)
    else:
        if scheme in ("tls", "wss"):
            kw["security"] = _security(scheduler, scheme)
        _reachable(scheduler, host, port, CONNECT_TIMEOUT_S)
    return _bounded_client(scheduler, CONNECT_TIMEOUT_S, **kw)


def close(client: Any, *, own_cluster: bool) -> None:
    """Close the client, and the local cluster it made (an outside cluster is left up)."""
    cluster = client.cluster if own_cluster else None
    client.close()
    if cluster is not None:
        cluster.close()


def run_on_dask(client: Any, job: Job, cases: Sequence[tuple[int, dict[str, Value]]], *,
                workers: int, on_start: Callable[[int, int], None] | None = None
                ) -> Iterator[list[dict[str, Any]]]:
    """The rows of each batch as it finishes (any order), on the cluster of ``client``.
    ``on_start(workers, batch)`` is told the cluster's worker count and the batch size before
    the first task is sent."""
    from dask.distributed import KilledWorker, as_completed
    n_workers = len(client.scheduler_info().get("workers", {})) or workers
    size = batch_size(len(cases), n_workers)
    if on_start:
        on_start(n_workers, size)
    job_f = client.scatter(job, broadcast=True)
    futures = {client.submit(run_batch, job_f, b, pure=False): b
               for b in batches(cases, size)}
    for fut in as_completed(futures):
        try:
            yield fut.result()
        except KilledWorker:
            first, last = futures[fut][0][0], futures[fut][-1][0]
            raise EhssError(f"the batch of cases {first}..{last} killed every Dask worker "
                            "that ran it (a crash in a run, or out of memory)") from None
