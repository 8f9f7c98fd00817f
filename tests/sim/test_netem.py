"""The link emulator over real TCP sockets: delay in each direction, outage, reset."""

import socket
import threading
import time

import pytest

from sim.netem import LinkEmulator


@pytest.fixture
def echo_server():
    srv = socket.socket()
    srv.bind(("127.0.0.1", 0))
    srv.listen()
    srv.settimeout(0.2)
    stop = threading.Event()

    def serve():
        while not stop.is_set():
            try:
                conn, _ = srv.accept()
            except OSError:
                continue
            threading.Thread(target=lambda c=conn: _echo(c), daemon=True).start()

    def _echo(conn):
        with conn:
            try:
                while data := conn.recv(4096):
                    conn.sendall(data)
            except OSError:  # the proxy reset the connection (test_reset_drops_connections)
                pass

    server = threading.Thread(target=serve, daemon=True)
    server.start()
    yield srv.getsockname()[1]
    stop.set()
    server.join(timeout=2)  # the accept loop ends before its socket is closed
    srv.close()


def rtt(sock, payload=b"x"):
    t0 = time.monotonic()
    sock.sendall(payload)
    got = b""
    while len(got) < len(payload):
        got += sock.recv(4096)
    assert got == payload
    return time.monotonic() - t0


def test_delay_adds_twice_per_round_trip_and_clears(echo_server):
    em = LinkEmulator("127.0.0.1", echo_server).start()
    try:
        with socket.create_connection(("127.0.0.1", em.port), timeout=5) as s:
            base = rtt(s)
            em.set(delay_s=0.15)
            slow = rtt(s)
            em.set(delay_s=0.0)
            fast = rtt(s)
        assert base < 0.1
        assert 0.29 <= slow < 0.6  # 150 ms each way
        assert fast < 0.1
    finally:
        em.stop()


def test_blackhole_holds_traffic_until_cleared_and_keeps_order(echo_server):
    em = LinkEmulator("127.0.0.1", echo_server).start()
    try:
        with socket.create_connection(("127.0.0.1", em.port), timeout=5) as s:
            em.set(blackhole=True)
            s.sendall(b"abc")
            s.settimeout(0.4)
            with pytest.raises(TimeoutError):
                s.recv(10)
            em.set(blackhole=False)
            s.settimeout(5)
            got = b""
            while len(got) < 3:
                got += s.recv(10)
            assert got == b"abc"
    finally:
        em.stop()


def test_reset_drops_connections(echo_server):
    em = LinkEmulator("127.0.0.1", echo_server).start()
    try:
        with socket.create_connection(("127.0.0.1", em.port), timeout=5) as s:
            rtt(s)
            em.reset()
            s.settimeout(2)
            assert s.recv(10) == b""  # closed by the proxy
    finally:
        em.stop()


def test_negative_delay_rejected(echo_server):
    em = LinkEmulator("127.0.0.1", echo_server)
    with pytest.raises(ValueError, match="delay_s"):
        em.set(delay_s=-1)
