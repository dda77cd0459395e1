"""A router on a TLS endpoint with mutual TLS (docs/deployment.md, "TLS on untrusted
networks"): `shoal router --listen tls/... --zenoh-config FILE`, clients configured the same way.
Certificates are made for the test with the `openssl` command line (a CA, the router's for
localhost, a client's): with the CA's certificates messages pass; a client without one, or one
that does not trust the router's CA, is refused."""

import json
import shutil
import signal
import subprocess

import pytest
from fleet import shoal_cmd, wait_for

from shoal.runtime.transport import ZenohBus, ZenohOptions, config_file_extra, free_port

pytestmark = [pytest.mark.e2e,
              pytest.mark.skipif(shutil.which("openssl") is None, reason="no openssl CLI")]


def openssl(*args, cwd):
    subprocess.run(["openssl", *args], cwd=cwd, check=True, capture_output=True)


def make_pki(d, ca="ca"):
    """A CA and certificates signed by it for the router and a client (localhost)."""
    openssl("req", "-x509", "-newkey", "rsa:2048", "-nodes", "-keyout", f"{ca}.key", "-out",
            f"{ca}.crt", "-days", "2", "-subj", f"/CN=shoal-test-{ca}", cwd=d)
    (d / "san.ext").write_text("subjectAltName=DNS:localhost,IP:127.0.0.1\n")
    for name in ("router", "client"):
        openssl("req", "-newkey", "rsa:2048", "-nodes", "-keyout", f"{name}.key", "-out",
                f"{name}.csr", "-subj", f"/CN={name}", cwd=d)
        openssl("x509", "-req", "-in", f"{name}.csr", "-CA", f"{ca}.crt", "-CAkey", f"{ca}.key",
                "-CAcreateserial", "-out", f"{name}.crt", "-days", "2", "-extfile", "san.ext",
                cwd=d)


def config(path, **keys):
    path.write_text(json.dumps({f"transport/link/tls/{k}": v for k, v in keys.items()}))
    return str(path)


def client(endpoint, conf):
    return ZenohBus(ZenohOptions(mode="client", connect=[endpoint],
                                 extra={**config_file_extra(conf), "connect/timeout_ms": 3000}))


def test_mutual_tls_router_admits_only_clients_with_the_fleet_ca(tmp_path):
    pki, other = tmp_path / "pki", tmp_path / "other"
    pki.mkdir()
    other.mkdir()
    make_pki(pki)
    make_pki(other, ca="other-ca")  # a second CA: its certificates are strangers to the fleet
    router_conf = config(tmp_path / "router.json", listen_private_key=str(pki / "router.key"),
                         listen_certificate=str(pki / "router.crt"),
                         root_ca_certificate=str(pki / "ca.crt"), enable_mtls=True)
    member = config(tmp_path / "member.json", root_ca_certificate=str(pki / "ca.crt"),
                    connect_private_key=str(pki / "client.key"),
                    connect_certificate=str(pki / "client.crt"), enable_mtls=True)
    no_cert = config(tmp_path / "no-cert.json", root_ca_certificate=str(pki / "ca.crt"))
    stranger = config(tmp_path / "stranger.json", root_ca_certificate=str(pki / "ca.crt"),
                      connect_private_key=str(other / "client.key"),
                      connect_certificate=str(other / "client.crt"), enable_mtls=True)
    port = free_port()
    log = open(tmp_path / "router.log", "wb")
    router = subprocess.Popen(shoal_cmd("router", "--listen", f"tls/127.0.0.1:{port}",
                                        "--zenoh-config", router_conf),
                              stdout=log, stderr=subprocess.STDOUT, start_new_session=True)
    sessions = []
    try:
        wait_for(lambda: b"listening" in (tmp_path / "router.log").read_bytes()
                 or router.poll() is not None, "the router")
        assert router.poll() is None, (tmp_path / "router.log").read_text()
        assert b"TLS" in (tmp_path / "router.log").read_bytes()
        endpoint = f"tls/localhost:{port}"
        got: list[bytes] = []
        sub = client(endpoint, member)
        sessions.append(sub)
        sub.subscribe("shoal/tls/**", lambda k, p: got.append(p))
        pub = client(endpoint, member)
        sessions.append(pub)
        for conf in (no_cert, stranger):  # no certificate; one of another CA
            with pytest.raises(Exception, match="Unable to connect"):
                sessions.append(client(endpoint, conf))
        with pytest.raises(Exception, match="Unable to connect"):  # plain TCP on a TLS port
            sessions.append(ZenohBus(ZenohOptions(mode="client", connect=[f"tcp/127.0.0.1:{port}"],
                                                  extra={"connect/timeout_ms": 2000})))

        def delivered():
            pub.publish("shoal/tls/x", b"over-tls")
            return got

        wait_for(delivered, "a message between two mTLS clients", timeout=20)
    finally:
        for s in sessions:
            s.close()
        router.send_signal(signal.SIGTERM)
        try:
            router.wait(10)
        except subprocess.TimeoutExpired:
            router.kill()
        log.close()
    assert router.returncode == 0
