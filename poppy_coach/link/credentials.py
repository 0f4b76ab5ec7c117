"""The clinic link's credentials: a CA, certificates, passwords, one bundle per peer role.

``poppy-coach credentials DIR`` (run by scripts/install.sh, as root) writes::

    DIR/tls/ca.pem  ca.key            the clinic's CA (its key root-only: to issue more)
    DIR/tls/robot.pem  robot.key      the robot's certificate (its names: --name)
    DIR/credentials                   user:password of the peers the robot lets in
    DIR/clients/<role>/               for host, remote, collector: ca.pem, <role>.pem,
                                      <role>.key, password and a config.toml whose [link]
                                      connects to the robot; copy it to that machine

Keys are ECDSA P-256, certificates X.509 v3 signed by the CA (SHA-256); passwords are 32
random URL-safe characters (``secrets``). Secrets are created private (0600) and then given
to ``group`` (0640) where the service must read them; nothing is ever readable by others.
Nothing is overwritten: credentials that exist are an error, so that paired peers keep
working after an upgrade.
"""

from __future__ import annotations

import datetime
import ipaddress
import os
import secrets
from dataclasses import dataclass
from pathlib import Path
from typing import Sequence

from poppy_coach.errors import InputError
from poppy_coach.fileio import fsync_directory
from poppy_coach.link_checks import ROLES

__all__ = ["Credentials", "DEFAULT_PORT", "create_credentials", "existing_credentials",
           "robot_link_settings", "write_robot_config"]

DEFAULT_PORT = 7447
CA_DAYS = 3650
LEAF_DAYS = 3650  # a robot in a clinic is not renewed every year; the CA can issue anew


@dataclass(frozen=True)
class Credentials:
    """Where ``create_credentials`` wrote everything."""
    directory: Path
    ca: Path
    robot_certificate: Path
    robot_key: Path
    credentials_file: Path
    clients: dict[str, Path]  # role -> its bundle's directory


def create_credentials(directory: str | os.PathLike, *, names: Sequence[str],
                       group: str | None = None, site: str = "clinic", robot: str = "poppy",
                       port: int = DEFAULT_PORT) -> Credentials:
    """Write the CA, the robot's certificate for ``names`` (host names or IP addresses the
    peers connect to; the first goes into the bundles' endpoint), the credentials file and
    the peers' bundles. ``group``: the service's group, which may read the robot's key and
    the credentials file (None: the caller's own). Raises InputError if any exists."""
    from cryptography.hazmat.primitives.asymmetric import ec

    if not names:
        raise InputError(None, "the robot's certificate needs at least one name (--name)")
    out = Path(directory)
    layout = _layout(out)
    for path in [layout.ca, layout.credentials_file, *layout.clients.values()]:
        if path.exists():
            raise InputError(path, "exists already: the credentials are kept (remove "
                                   f"{out / 'tls'}, {layout.credentials_file} and "
                                   f"{out / 'clients'} to make new ones)")
    gid = _gid(group)
    for sub, mode in ((out / "tls", 0o750), (out / "clients", 0o700)):
        sub.mkdir(parents=True, exist_ok=True)
        os.chmod(sub, mode)
    os.chown(out / "tls", -1, gid)

    ca_key = ec.generate_private_key(ec.SECP256R1())
    ca_cert = _ca_certificate(ca_key, f"poppy-coach CA {site}/{robot}")
    _write(out / "tls" / "ca.key", _key_pem(ca_key), 0o600)
    robot_key = ec.generate_private_key(ec.SECP256R1())
    _write(layout.robot_key, _key_pem(robot_key), 0o640, gid)
    _write(layout.robot_certificate,
           _cert_pem(_leaf(ca_key, ca_cert, robot_key, names[0], names)), 0o644)

    passwords = {role: secrets.token_urlsafe(24) for role in ROLES}
    for role, bundle in layout.clients.items():
        bundle.mkdir(mode=0o700)
        key = ec.generate_private_key(ec.SECP256R1())
        _write(bundle / "ca.pem", _cert_pem(ca_cert), 0o600)
        _write(bundle / f"{role}.key", _key_pem(key), 0o600)
        _write(bundle / f"{role}.pem", _cert_pem(_leaf(ca_key, ca_cert, key, role, [role])),
               0o600)
        _write(bundle / "password", passwords[role].encode() + b"\n", 0o600)
        _write(bundle / "config.toml", _client_config(role, names[0], port, site, robot),
               0o600)
    lines = "".join(f"{role}:{password}\n" for role, password in passwords.items())
    _write(layout.credentials_file, lines.encode(), 0o640, gid)
    # Last, so that a half-made directory (an interrupted run) has no CA certificate.
    _write(layout.ca, _cert_pem(ca_cert), 0o644)
    return layout


def existing_credentials(directory: str | os.PathLike) -> Credentials | None:
    """The credentials in ``directory``; None if there are none; InputError naming the
    missing file if they are incomplete (an interrupted run: remove them, run again)."""
    layout = _layout(Path(directory))
    if not layout.ca.exists():
        return None
    bundles = [layout.clients[role] / name for role in ROLES
               for name in ("ca.pem", f"{role}.pem", f"{role}.key", "password", "config.toml")]
    for path in [layout.robot_certificate, layout.robot_key, layout.credentials_file, *bundles]:
        if not path.exists():
            raise InputError(path, "missing: the credentials are incomplete")
    return layout


def write_robot_config(path: str | os.PathLike, credentials: Credentials, *,
                       group: str | None = None, port: int = DEFAULT_PORT) -> None:
    """A new configuration file (every key at its default) whose [link] is the robot's
    secure one; 0640, group ``group``. Refuses to overwrite."""
    from poppy_coach.config import Config, LinkConfig, dumps_config

    path = Path(path)
    if path.exists():
        raise InputError(path, "exists already (kept)")
    link = LinkConfig(**robot_link_settings(credentials, port=port))
    _write(path, dumps_config(Config(link=link)).encode(), 0o640, _gid(group))


def robot_link_settings(credentials: Credentials, *, port: int = DEFAULT_PORT) -> dict:
    """The robot's [link] keys for these credentials: it listens on tls/ on every address,
    mutual TLS, passwords and the access-control list on."""
    return {"listen": [f"tls/0.0.0.0:{port}"], "connect": [],
            "tls_ca": str(credentials.ca), "tls_certificate": str(credentials.robot_certificate),
            "tls_key": str(credentials.robot_key), "tls_mutual": True,
            "credentials_file": str(credentials.credentials_file), "access_control": True}


def _layout(out: Path) -> Credentials:
    return Credentials(directory=out, ca=out / "tls" / "ca.pem",
                       robot_certificate=out / "tls" / "robot.pem",
                       robot_key=out / "tls" / "robot.key",
                       credentials_file=out / "credentials",
                       clients={role: out / "clients" / role for role in ROLES})


def _gid(group: str | None) -> int:
    """The id of ``group``; None: -1, which chown and _write take as "unchanged"."""
    if group is None:
        return -1
    import grp  # POSIX only; credentials are made on the robot

    try:
        return grp.getgrnam(group).gr_gid
    except KeyError:
        raise InputError(None, f"no group {group!r} on this machine", where="--group") from None


def _write(path: Path, data: bytes, mode: int, gid: int = -1) -> None:
    """Create ``path`` private (0600, never readable by others, even for a moment), then
    give it ``mode`` and group ``gid``; fsynced."""
    fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o600)
    try:
        os.write(fd, data)
        os.fsync(fd)
        if gid != -1:
            os.fchown(fd, -1, gid)
        os.fchmod(fd, mode)
    finally:
        os.close(fd)
    fsync_directory(path.parent)


def _client_config(role: str, robot_name: str, port: int, site: str, robot: str) -> bytes:
    """A bundle's configuration: its paths are relative, so the bundle can be copied."""
    from poppy_coach.config import Config, LinkConfig, dumps_config

    link = LinkConfig(connect=[f"tls/{robot_name}:{port}"], site=site, robot=robot,
                      tls_ca="ca.pem", tls_certificate=f"{role}.pem", tls_key=f"{role}.key",
                      tls_mutual=True, user=role, password_file="password")
    text = dumps_config(Config(link=link))
    return text.replace("(read from defaults only)", f"of the {role}, for robot {robot_name}",
                        1).encode()


def _name(common_name: str):
    from cryptography import x509
    from cryptography.x509.oid import NameOID

    return x509.Name([x509.NameAttribute(NameOID.COMMON_NAME, common_name)])


def _ca_certificate(key, common_name: str):
    from cryptography import x509
    from cryptography.hazmat.primitives import hashes

    now = datetime.datetime.now(datetime.timezone.utc)
    usage = x509.KeyUsage(digital_signature=False, content_commitment=False,
                          key_encipherment=False, data_encipherment=False, key_agreement=False,
                          key_cert_sign=True, crl_sign=True, encipher_only=False,
                          decipher_only=False)
    return (x509.CertificateBuilder().subject_name(_name(common_name))
            .issuer_name(_name(common_name)).public_key(key.public_key())
            .serial_number(x509.random_serial_number())
            .not_valid_before(now - datetime.timedelta(minutes=5))
            .not_valid_after(now + datetime.timedelta(days=CA_DAYS))
            .add_extension(x509.BasicConstraints(ca=True, path_length=0), critical=True)
            .add_extension(usage, critical=True)
            .sign(key, hashes.SHA256()))


def _leaf(ca_key, ca_cert, key, common_name: str, names: Sequence[str]):
    """A certificate for ``common_name`` (the role a peer's ACL subject names), valid for
    ``names``, usable by a server and a client (either side of a link may listen)."""
    from cryptography import x509
    from cryptography.hazmat.primitives import hashes
    from cryptography.x509.oid import ExtendedKeyUsageOID

    alt_names = []
    for name in names:
        try:
            alt_names.append(x509.IPAddress(ipaddress.ip_address(name)))
        except ValueError:
            alt_names.append(x509.DNSName(name))
    now = datetime.datetime.now(datetime.timezone.utc)
    return (x509.CertificateBuilder().subject_name(_name(common_name))
            .issuer_name(ca_cert.subject).public_key(key.public_key())
            .serial_number(x509.random_serial_number())
            .not_valid_before(now - datetime.timedelta(minutes=5))
            .not_valid_after(now + datetime.timedelta(days=LEAF_DAYS))
            .add_extension(x509.BasicConstraints(ca=False, path_length=None), critical=True)
            .add_extension(x509.SubjectAlternativeName(alt_names), critical=False)
            .add_extension(x509.ExtendedKeyUsage([ExtendedKeyUsageOID.SERVER_AUTH,
                                                  ExtendedKeyUsageOID.CLIENT_AUTH]),
                           critical=False)
            .sign(ca_key, hashes.SHA256()))


def _key_pem(key) -> bytes:
    from cryptography.hazmat.primitives import serialization

    return key.private_bytes(serialization.Encoding.PEM, serialization.PrivateFormat.PKCS8,
                             serialization.NoEncryption())


def _cert_pem(cert) -> bytes:
    from cryptography.hazmat.primitives import serialization

    return cert.public_bytes(serialization.Encoding.PEM)
