"""A TCP relay that adds delay and jitter to a link, in user space (this kernel has no netem).

    python -m hil.testing.delay_relay --listen 10.77.1.3:7448 --to 10.77.1.1:7447 --delay-ms 1 --jitter-ms 0.2

Every byte chunk read on one side is written to the other `delay + U(0, jitter)` after it was
read, never before an earlier chunk (TCP keeps order, so jitter cannot reorder). Both
directions get the delay: a round trip through the relay gains 2 x delay. One connection is
relayed per accepted client; prints ``ready relay <listen> -> <to>`` once listening.
"""
from __future__ import annotations

import argparse
import heapq
import random
import socket
import sys
import threading
import time

CHUNK_BYTES = 65536


def delivery_time_s(read_s: float, delay_s: float, jitter_s: float, previous_s: float, rng: random.Random) -> float:
    """When a chunk read at `read_s` goes out: after its delay and jitter, and not before the previous one."""
    return max(previous_s, read_s + delay_s + (rng.uniform(0.0, jitter_s) if jitter_s > 0 else 0.0))


def _pipe(src: socket.socket, dst: socket.socket, delay_s: float, jitter_s: float, rng: random.Random) -> None:
    """Read `src`, write `dst` with the delay; a writer thread sleeps until each chunk is due."""
    queue: list[tuple[float, int, bytes]] = []
    cond = threading.Condition()
    closed = [False]

    def writer() -> None:
        while True:
            with cond:
                while not queue and not closed[0]:
                    cond.wait()
                if not queue:
                    break
                due, _, data = queue[0]
                wait_s = due - time.monotonic()
                if wait_s > 0:
                    cond.wait(wait_s)  # the delay being modelled (a new chunk only ever comes later)
                    continue
                heapq.heappop(queue)
            try:
                dst.sendall(data)
            except OSError:
                break
        try:
            dst.shutdown(socket.SHUT_WR)
        except OSError:
            pass

    threading.Thread(target=writer, daemon=True).start()
    previous, n = 0.0, 0
    while True:
        try:
            data = src.recv(CHUNK_BYTES)
        except OSError:
            data = b""
        with cond:
            if not data:
                closed[0] = True
                cond.notify()
                return
            previous = delivery_time_s(time.monotonic(), delay_s, jitter_s, previous, rng)
            heapq.heappush(queue, (previous, n, data))
            n += 1
            cond.notify()


def _split(address: str) -> tuple[str, int]:
    host, _, port = address.rpartition(":")
    if not host or not port.isdigit():
        raise ValueError(f"address {address!r}: expected HOST:PORT")
    return host, int(port)


def serve(listen: str, to: str, delay_s: float, jitter_s: float, seed: int, out=sys.stdout) -> None:
    server = socket.create_server(_split(listen), reuse_port=False)
    rng = random.Random(seed)
    print(f"ready relay {listen} -> {to}", file=out, flush=True)
    while True:
        client, _ = server.accept()
        try:
            upstream = socket.create_connection(_split(to))
        except OSError as exc:
            print(f"relay: cannot reach {to}: {exc}", file=sys.stderr, flush=True)
            client.close()
            continue
        for sock in (client, upstream):
            sock.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
        for a, b in ((client, upstream), (upstream, client)):
            threading.Thread(target=_pipe, args=(a, b, delay_s, jitter_s, random.Random(rng.random())),
                             daemon=True).start()


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m hil.testing.delay_relay", description=__doc__.splitlines()[0])
    p.add_argument("--listen", required=True, metavar="HOST:PORT")
    p.add_argument("--to", required=True, metavar="HOST:PORT")
    p.add_argument("--delay-ms", type=float, default=0.0, help="added one-way delay, each direction (ms)")
    p.add_argument("--jitter-ms", type=float, default=0.0, help="plus a uniform 0..jitter (ms)")
    p.add_argument("--seed", type=int, default=1, help="seed of the jitter")
    args = p.parse_args(argv)
    if args.delay_ms < 0 or args.jitter_ms < 0:
        print("relay: --delay-ms and --jitter-ms must be >= 0", file=sys.stderr)
        return 2
    try:
        serve(args.listen, args.to, args.delay_ms / 1e3, args.jitter_ms / 1e3, args.seed)
    except (OSError, ValueError) as exc:
        print(f"relay: {exc}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    sys.exit(main())
