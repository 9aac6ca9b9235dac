"""The link over Zenoh's mutual TLS with access control (stepmpc.link, stepmpc.link_certs), for
real on loopback: the runtime's certificate commands the hardware; a peer without a certificate,
with one from another authority, or over plain tcp cannot connect, and its commands never
arrive; the observer's certificate connects and receives, but may not command. And a session
runs over it."""

import dataclasses
import json
import time

import pytest

from stepmpc.config import ConfigError, load_config
from stepmpc.link import (Publisher, free_tcp_endpoint, hardware_session, keys, observer_session, open_session,
                          runtime_session, subscribe, tls_settings)
from stepmpc.link_certs import IDENTITIES, make_certificates
from stepmpc.messages import JointCommand

CONNECT_WAIT = 3.0  # s a peer that can connect gets to do so (loopback: well under a second)


@pytest.fixture(scope="module")
def certificates(tmp_path_factory):
    """The link's certificates, and a second authority's (a stranger's) in another directory."""
    directory, stranger = tmp_path_factory.mktemp("certs"), tmp_path_factory.mktemp("stranger")
    make_certificates(directory)
    make_certificates(stranger)
    return directory, stranger


def _tls_link(link, directory, endpoint):
    return dataclasses.replace(link, certificates=str(directory), listen=(endpoint,), connect=(endpoint,))


class Hardware:
    """The hardware side's session (TLS, access control): counts the commands that arrive and
    publishes sensor bytes."""

    def __init__(self, link):
        self.session = hardware_session(link)
        self.keys = keys(link.robot_id)
        self.commands: list[bytes] = []
        self.subscriber = subscribe(self.session, self.keys.command, self.commands.append)

    def publish_sensor(self) -> None:
        self.session.put(self.keys.sensor, b"packet")

    def close(self) -> None:
        self.subscriber.undeclare()
        self.session.close()


def _command_bytes(robot_id: int) -> bytes:
    from stepmpc.messages import encode

    return encode(JointCommand(seq=1), robot_id)


def _try(session, link, hardware: Hardware, until_received: bool) -> tuple[int, int]:
    """From `session`: subscribe to the sensor key, send commands for a while (until one arrives
    when `until_received`, else for CONNECT_WAIT s), the hardware publishing sensor bytes; returns
    (commands that arrived at the hardware, sensor messages received)."""
    received = []
    subscriber = subscribe(session, hardware.keys.sensor, received.append)
    publisher = Publisher(session, hardware.keys.command, link.robot_id)
    before = len(hardware.commands)
    end = time.perf_counter() + CONNECT_WAIT
    while time.perf_counter() < end and not (until_received and len(hardware.commands) > before and received):
        publisher.put_bytes(_command_bytes(link.robot_id))
        hardware.publish_sensor()
        time.sleep(0.05)
    time.sleep(0.2)
    publisher.undeclare()
    subscriber.undeclare()
    return len(hardware.commands) - before, len(received)


def test_only_the_runtimes_certificate_commands_the_hardware(config, certificates):
    directory, stranger = certificates
    endpoint = "tls/" + free_tcp_endpoint().removeprefix("tcp/")
    link = _tls_link(config.hardware.link, directory, endpoint)
    hardware = Hardware(link)
    try:
        runtime = runtime_session(link)
        try:
            commands, sensor = _try(runtime, link, hardware, until_received=True)
        finally:
            runtime.close()
        assert commands > 0 and sensor > 0, "the runtime's certificate must connect and command"

        observer = observer_session(link)
        try:
            commands, sensor = _try(observer, link, hardware, until_received=False)
        finally:
            observer.close()
        assert sensor > 0, "the observer's certificate connects and receives"
        assert commands == 0, "the observer's commands must never arrive"

        # A peer that trusts the link's authority but has no certificate of its own.
        without = dict(tls_settings(link, "runtime"))
        for key in ("listen_certificate", "listen_private_key", "connect_certificate", "connect_private_key"):
            del without[key]
        strangers = {
            "no certificate": without,
            "another authority's runtime certificate": tls_settings(dataclasses.replace(link, certificates=str(stranger)),
                                                                   "runtime"),
        }
        for who, tls in strangers.items():
            session = open_session("peer", (), [endpoint], link.low_latency, tls)
            try:
                commands, sensor = _try(session, link, hardware, until_received=False)
                connected = list(session.info.peers_zid())
            finally:
                session.close()
            assert (commands, sensor, connected) == (0, 0, []), f"{who}: connected or commanded"
        # Plain tcp to the same port: the TLS listener refuses it.
        plain = open_session("peer", (), ["tcp/" + endpoint.removeprefix("tls/")], link.low_latency)
        try:
            assert _try(plain, link, hardware, until_received=False) == (0, 0)
        finally:
            plain.close()
    finally:
        hardware.close()


def test_certificates_are_checked_when_the_link_is_configured(config, tmp_path):
    link = config.hardware.link
    with pytest.raises(ConfigError, match="ca.pem is missing"):
        tls_settings(dataclasses.replace(link, certificates=str(tmp_path)), "runtime")
    with pytest.raises(ConfigError, match="needs certificates"):
        load_config(overrides=['hardware.link.listen=["tls/127.0.0.1:7447"]'])
    with pytest.raises(ConfigError, match="every endpoint must be tls"):
        load_config(overrides=[f'hardware.link.certificates="{tmp_path}"'])


def test_the_certificates_name_the_identities(certificates):
    from cryptography import x509

    directory, _ = certificates
    for identity, common_name in IDENTITIES.items():
        certificate = x509.load_pem_x509_certificate((directory / f"{identity}.pem").read_bytes())
        assert certificate.subject.rfc4514_string() == f"CN={common_name}"
        assert (directory / f"{identity}.key").stat().st_mode & 0o077 == 0  # the owner's only


def test_a_session_runs_over_tls(certificates, tmp_path, monkeypatch):
    from stepmpc.app.session import run_session
    from stepmpc.config import OVERRIDES_ENV

    directory, _ = certificates
    monkeypatch.setenv(OVERRIDES_ENV, json.dumps([
        f'hardware.link.certificates="{directory}"', 'hardware.link.listen=["tls/127.0.0.1:7447"]',
        'hardware.link.connect=["tls/127.0.0.1:7447"]']))
    summary = run_session("stand", "lmpc", out_dir=tmp_path, duration=1.0, plots=False, progress=None)
    assert summary["survived"] and summary["deadline_misses"] == 0, summary
    assert summary["exit_codes"] == {"sim": 0, "runtime": 0}
