"""TLS on ``mpo serve``'s front, in process (no Ray): a client that trusts the front's
certificate acts and checks health; one that trusts another certificate, or talks plain
TCP, is refused at the handshake and never reaches ``Act``; the self-signed pair's files
(key mode 0600) and the names it covers; PEM files that are not a pair fail clearly."""

from __future__ import annotations

import stat

import grpc
import numpy as np
import pytest
from cryptography import x509

from learner.contract.config import ConfigError
from learner.serve.front import ActFront
from learner.serve.policies import PolicySet
from learner.serve.remote import PolicyClient
from learner.serve.tls import read_pair, self_signed, serve_hosts, write_self_signed
from tests.learner.serve.test_front import TOKEN, bundle


@pytest.fixture(scope="module")
def tls_front(tmp_path_factory):
    folder = tmp_path_factory.mktemp("export")
    pair, cert = write_self_signed(folder, "127.0.0.1")
    policies = PolicySet(bundle())
    calls = []

    def backend(pid, batch):
        calls.append(pid)
        return policies.run(pid, batch)

    server = ActFront(policies.catalog, backend, TOKEN, tls=pair).start()
    yield server, cert, calls
    server.drain(linger=0.0, grace=0.0)


def test_a_client_trusting_the_certificate_acts_and_checks_health(tls_front):
    server, cert, calls = tls_front
    assert server.tls
    client = PolicyClient(f"127.0.0.1:{server.port}", TOKEN, tls_ca=cert)
    try:
        action, dist = client.act("attacker", np.zeros(13, np.float32))
        assert action.shape == (2,) and np.isfinite(dist).all()
        assert client.status() == "SERVING"
    finally:
        client.close()
    # by name too: the certificate covers localhost
    client = PolicyClient(f"localhost:{server.port}", TOKEN, tls_ca=cert)
    try:
        assert client.status() == "SERVING"
    finally:
        client.close()


def test_a_client_trusting_another_certificate_is_refused(tls_front, tmp_path):
    server, _, calls = tls_front
    _, other = write_self_signed(tmp_path, "127.0.0.1")  # same names, another key
    before = len(calls)
    client = PolicyClient(f"127.0.0.1:{server.port}", TOKEN, tls_ca=other)
    try:
        with pytest.raises(grpc.RpcError) as err:
            client.act("attacker", np.zeros(13, np.float32), timeout=5.0)
        assert err.value.code() == grpc.StatusCode.UNAVAILABLE
        with pytest.raises(grpc.RpcError):
            client.status(timeout=5.0)
    finally:
        client.close()
    assert len(calls) == before  # nothing reached the backend


def test_a_plain_tcp_client_gets_no_answer(tls_front):
    server, _, calls = tls_front
    before = len(calls)
    client = PolicyClient(f"127.0.0.1:{server.port}", TOKEN)
    try:
        with pytest.raises(grpc.RpcError) as err:
            client.act("attacker", np.zeros(13, np.float32), timeout=5.0)
        assert err.value.code() == grpc.StatusCode.UNAVAILABLE
    finally:
        client.close()
    assert len(calls) == before


def test_the_self_signed_pair_its_files_and_names(tmp_path):
    pair, cert_path = write_self_signed(tmp_path, "10.1.2.3")
    assert cert_path == tmp_path / "tls" / "cert.pem"
    assert cert_path.read_bytes() == pair.cert
    key = tmp_path / "tls" / "key.pem"
    assert key.read_bytes() == pair.key
    assert stat.S_IMODE(key.stat().st_mode) == 0o600
    cert = x509.load_pem_x509_certificate(pair.cert)
    names = cert.extensions.get_extension_for_class(x509.SubjectAlternativeName).value
    ips = {str(ip) for ip in names.get_values_for_type(x509.IPAddress)}
    assert ips == {"10.1.2.3", "127.0.0.1", "::1"}
    assert names.get_values_for_type(x509.DNSName) == ["localhost"]
    # every interface: the certificate covers the loopback names only
    assert serve_hosts("0.0.0.0") == ["localhost", "127.0.0.1", "::1"]
    # a new pair each time
    assert self_signed(["localhost"]).key != self_signed(["localhost"]).key


def test_files_that_are_not_a_pem_pair_fail_clearly(tmp_path):
    pair, cert = write_self_signed(tmp_path, "127.0.0.1")
    key = tmp_path / "tls" / "key.pem"
    assert read_pair(cert, key) == pair
    with pytest.raises(ConfigError, match="no PEM private key"):
        read_pair(cert, cert)
    with pytest.raises(ConfigError, match="no PEM certificate"):
        read_pair(key, key)
    with pytest.raises(ConfigError, match="cannot read"):
        read_pair(tmp_path / "missing.pem", key)
