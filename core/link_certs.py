"""Certificates for the link over Zenoh's TLS with client certificates (mutual TLS).

`make_certificates(directory)` (`stepmpc link certs DIR`) writes a certificate authority and one
certificate and private key per identity, signed by it, with the `cryptography` library:

    ca.pem                        the authority: both sides trust only certificates it signed
    hardware.pem, hardware.key    the hardware side (emulator or robot), the TLS server: its names
                                  (`hardware_hosts`: DNS names or IP addresses the runtime
                                  connects to) are checked by the runtime
    runtime.pem, runtime.key      the runtime: the only identity the hardware lets put on the
                                  command and arm keys (`stepmpc.link`, access control)
    observer.pem, observer.key    tools (the session's progress display, a viewer): may
                                  subscribe, may not command

Each certificate's common name is its identity (IDENTITIES). Keys are ECDSA P-256, PKCS#8 PEM,
readable by the owner only; certificates last `days` days. The hardware machine needs ca.pem and
hardware.*, the runtime's ca.pem and runtime.*; a key never has to leave its machine's copy.
"""

from __future__ import annotations

import datetime
import ipaddress
import os
from pathlib import Path

# Common name of each identity's certificate: what the hardware's access-control rules match.
IDENTITIES = {"hardware": "stepmpc-hardware", "runtime": "stepmpc-runtime", "observer": "stepmpc-observer"}
CA_NAME = "stepmpc link CA"
DEFAULT_HOSTS = ("localhost", "127.0.0.1")


def certificate_path(directory: str | Path, identity: str) -> Path:
    return Path(directory) / ("ca.pem" if identity == "ca" else f"{identity}.pem")


def key_path(directory: str | Path, identity: str) -> Path:
    return Path(directory) / f"{identity}.key"


def _subject_alternative_names(hosts) -> list:
    from cryptography import x509

    names = []
    for host in hosts:
        try:
            names.append(x509.IPAddress(ipaddress.ip_address(host)))
        except ValueError:
            names.append(x509.DNSName(host))
    return names


def _write_key(path: Path, key) -> None:
    from cryptography.hazmat.primitives import serialization

    data = key.private_bytes(serialization.Encoding.PEM, serialization.PrivateFormat.PKCS8,
                             serialization.NoEncryption())
    descriptor = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o600)
    with os.fdopen(descriptor, "wb") as stream:
        stream.write(data)


def make_certificates(directory: str | Path, hardware_hosts=DEFAULT_HOSTS, days: int = 365) -> list[Path]:
    """Write the authority and the three identities' certificates and keys into `directory`
    (created; existing files are replaced); returns the paths written."""
    from cryptography import x509
    from cryptography.hazmat.primitives import hashes, serialization
    from cryptography.hazmat.primitives.asymmetric import ec
    from cryptography.x509.oid import ExtendedKeyUsageOID, NameOID

    if days < 1:
        raise ValueError(f"days must be >= 1 (got {days})")
    if not hardware_hosts:
        raise ValueError("the hardware certificate needs at least one host name or address")
    directory = Path(directory)
    directory.mkdir(parents=True, exist_ok=True)
    now = datetime.datetime.now(datetime.timezone.utc)
    start, end = now - datetime.timedelta(minutes=5), now + datetime.timedelta(days=days)

    def name(common_name: str) -> x509.Name:
        return x509.Name([x509.NameAttribute(NameOID.COMMON_NAME, common_name)])

    ca_key = ec.generate_private_key(ec.SECP256R1())
    ca = (x509.CertificateBuilder().subject_name(name(CA_NAME)).issuer_name(name(CA_NAME))
          .public_key(ca_key.public_key()).serial_number(x509.random_serial_number())
          .not_valid_before(start).not_valid_after(end)
          .add_extension(x509.BasicConstraints(ca=True, path_length=0), critical=True)
          .add_extension(x509.KeyUsage(digital_signature=False, content_commitment=False, key_encipherment=False,
                                       data_encipherment=False, key_agreement=False, key_cert_sign=True,
                                       crl_sign=True, encipher_only=False, decipher_only=False), critical=True)
          .add_extension(x509.SubjectKeyIdentifier.from_public_key(ca_key.public_key()), critical=False)
          .sign(ca_key, hashes.SHA256()))
    written = [certificate_path(directory, "ca")]
    written[0].write_bytes(ca.public_bytes(serialization.Encoding.PEM))
    for identity, common_name in IDENTITIES.items():
        key = ec.generate_private_key(ec.SECP256R1())
        # Every identity may be either end of a TLS connection (in client mode both sides
        # connect to a router); the hardware's names are what the runtime checks.
        hosts = hardware_hosts if identity == "hardware" else (common_name,)
        certificate = (
            x509.CertificateBuilder().subject_name(name(common_name)).issuer_name(ca.subject)
            .public_key(key.public_key()).serial_number(x509.random_serial_number())
            .not_valid_before(start).not_valid_after(end)
            .add_extension(x509.BasicConstraints(ca=False, path_length=None), critical=True)
            .add_extension(x509.SubjectAlternativeName(_subject_alternative_names(hosts)), critical=False)
            .add_extension(x509.ExtendedKeyUsage([ExtendedKeyUsageOID.SERVER_AUTH, ExtendedKeyUsageOID.CLIENT_AUTH]),
                           critical=False)
            .add_extension(x509.AuthorityKeyIdentifier.from_issuer_public_key(ca_key.public_key()), critical=False)
            .sign(ca_key, hashes.SHA256()))
        certificate_path(directory, identity).write_bytes(certificate.public_bytes(serialization.Encoding.PEM))
        _write_key(key_path(directory, identity), key)
        written += [certificate_path(directory, identity), key_path(directory, identity)]
    return written
