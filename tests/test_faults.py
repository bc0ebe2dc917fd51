"""The seeded fault proxy, and mission upload + read-back through it at 20 % loss each way."""

from __future__ import annotations

import select
import socket
import time

import numpy as np
import pytest

from lab.testing.faults import FaultProxy, Faults


def test_fault_decisions_follow_the_rates_and_the_seed():
    f = Faults(drop=0.2, duplicate=0.1, reorder=0.05)
    rng1, rng2 = np.random.default_rng(7), np.random.default_rng(7)
    d1 = [f.decide(rng1) for _ in range(20000)]
    d2 = [f.decide(rng2) for _ in range(20000)]
    assert d1 == d2
    dropped = sum(c == 0 for c, _, _ in d1) / len(d1)
    dup = sum(c == 2 for c, _, _ in d1) / len(d1)
    assert 0.19 < dropped < 0.21 and 0.07 < dup < 0.09  # 0.1 of the 0.8 not dropped


def test_bad_rates_are_refused():
    with pytest.raises(ValueError, match="drop"):
        Faults(drop=1.5)


def _udp():
    s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    s.bind(("127.0.0.1", 0))
    return s


def _drain(sock, want, timeout_s=5.0):
    got = []
    while len(got) < want:
        ready, _, _ = select.select([sock], [], [], timeout_s)
        if not ready:
            break
        got.append(sock.recv(100))
    return got


def test_the_proxy_drops_duplicates_and_reorders_datagrams_upstream():
    server, client = _udp(), _udp()
    proxy = FaultProxy(server.getsockname(), up=Faults(drop=0.3, duplicate=0.2, reorder=0.2), seed=5).start()
    try:
        n = 400
        st = proxy.stats.up
        # The server reads while the client sends: a socket's default buffer holds only ~160 of
        # these datagrams, and the kernel drops what does not fit (CI lost 19 of 320 when all 400
        # were sent before the first read). A larger buffer is asked for too, as a second guard.
        server.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 1 << 20)
        got: list[int] = []
        for i in range(n):
            client.sendto(i.to_bytes(2, "big"), proxy.address)
            got += [int.from_bytes(d, "big") for d in _drain(server, n, 0)]
        # Then read until every datagram is in the proxy and each one's copies are here (not until
        # a 1 s gap, which a proxy stalled on a loaded machine cut short).
        deadline = time.monotonic() + 30
        while not (st.received == n and len(got) >= n - st.dropped + st.duplicated) and time.monotonic() < deadline:
            got += [int.from_bytes(d, "big") for d in _drain(server, 1, 0.05)]
        proxy.stop()
        assert st.received == n and st.dropped > 0 and st.duplicated > 0 and st.reordered > 0
        assert len(got) == st.delivered == n - st.dropped + st.duplicated
        assert any(b < a for a, b in zip(got, got[1:]))  # some arrive out of order
        assert len(set(got)) < len(got)                  # some twice
    finally:
        proxy.stop()
        server.close()
        client.close()


def test_the_proxy_answers_the_client_through_the_down_direction():
    server, client = _udp(), _udp()
    proxy = FaultProxy(server.getsockname(), seed=1).start()
    try:
        client.sendto(b"ping", proxy.address)
        server.settimeout(5)
        data, back = server.recvfrom(100)   # arrives from the proxy's upstream socket ...
        server.sendto(b"pong", back)        # ... and the answer goes back to the client
        assert data == b"ping" and _drain(client, 1) == [b"pong"]
        proxy.stop()
        assert proxy.stats.down.delivered == 1
    finally:
        proxy.stop()
        server.close()
        client.close()


def test_mission_upload_and_read_back_succeed_at_20_percent_loss_each_way():
    from lab.bench.reliability import upload_trials

    r = upload_trials(4, loss=0.2, duplicate=0.02, reorder=0.02, delay_s=0.002, jitter_s=0.002, seed=3,
                      timeout_s=0.15, retries=10)
    assert r.failures == [] and r.completed == 4 and r.crashes == 0
    assert r.proxy.up.dropped > 0 and r.proxy.down.dropped > 0  # the loss was real
    assert r.client_counters["lost"] > 0                          # and the client's link saw it
