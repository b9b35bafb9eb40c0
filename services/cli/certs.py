"""``tdacm certs generate DIR``: a CA and one certificate per identity of the secure deploy.

The common name of each certificate is the identity that the routers' access control names
(``deploy/secure/*-router.json5``, generated from the table in services/cli/acl.py): one per
service (``safety``, ``controller``, ``vehicle``, ``tendons``, ``force``, ``vision``, ``sim``,
``mocap``, ``reference``, ``recorder``, ``viewer``, ``foxglove``), the tools (``operator``, ``observer``,
``launcher``) and the two routers. A service finds its own as ``<instance>.pem`` in the
directory named by ``zenoh.tls_dir``. Certificates carry the DNS names and IP addresses given
with ``--san`` (default ``localhost`` and ``127.0.0.1``), which clients check on the routers';
put the machines' addresses there for a real deployment. ``--only NAME`` issues a subset (the
sim's identity has every sensor's rights: keep it off a real aircraft). Keys are ECDSA P-256,
written with mode 0600. Files: ``ca.pem`` and ``<name>.pem`` / ``<name>.key`` for each identity
(the CA's key is not kept: issue a new set to add one).

``tdacm certs acl aircraft|ground`` prints that router's access control.
"""

from __future__ import annotations

import argparse
import datetime as dt
import ipaddress
import os
import sys
from pathlib import Path

from services.cli.acl import SIDES, identity_names, router_config

IDENTITIES = identity_names()


def _name(cn: str):  # type: ignore[no-untyped-def]
    from cryptography import x509
    from cryptography.x509.oid import NameOID
    return x509.Name([x509.NameAttribute(NameOID.ORGANIZATION_NAME, "tdacm"),
                      x509.NameAttribute(NameOID.COMMON_NAME, cn)])


def _write_key(path: Path, key) -> None:  # type: ignore[no-untyped-def]
    from cryptography.hazmat.primitives import serialization
    data = key.private_bytes(serialization.Encoding.PEM, serialization.PrivateFormat.PKCS8,
                             serialization.NoEncryption())
    fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o600)
    with os.fdopen(fd, "wb") as f:
        f.write(data)


def generate(out: Path, sans: list[str], days: int = 365, identities: tuple[str, ...] = IDENTITIES
             ) -> list[Path]:
    """Write the CA and the identity certificates into ``out``; returns the files written."""
    from cryptography import x509
    from cryptography.hazmat.primitives import hashes, serialization
    from cryptography.hazmat.primitives.asymmetric import ec
    from cryptography.x509.oid import ExtendedKeyUsageOID

    out.mkdir(parents=True, exist_ok=True)
    now = dt.datetime.now(dt.UTC)
    ca_key = ec.generate_private_key(ec.SECP256R1())
    ca = (x509.CertificateBuilder().subject_name(_name("tdacm-ca")).issuer_name(_name("tdacm-ca"))
          .public_key(ca_key.public_key()).serial_number(x509.random_serial_number())
          .not_valid_before(now - dt.timedelta(minutes=5)).not_valid_after(now + dt.timedelta(days=days))
          .add_extension(x509.BasicConstraints(ca=True, path_length=0), critical=True)
          .add_extension(x509.KeyUsage(digital_signature=True, key_cert_sign=True, crl_sign=True,
                                       content_commitment=False, key_encipherment=False,
                                       data_encipherment=False, key_agreement=False,
                                       encipher_only=False, decipher_only=False), critical=True)
          .sign(ca_key, hashes.SHA256()))
    written = [out / "ca.pem"]
    written[0].write_bytes(ca.public_bytes(serialization.Encoding.PEM))
    alt: list[x509.GeneralName] = []
    for s in sans:
        try:
            alt.append(x509.IPAddress(ipaddress.ip_address(s)))
        except ValueError:
            alt.append(x509.DNSName(s))
    for cn in identities:
        key = ec.generate_private_key(ec.SECP256R1())
        names = [x509.DNSName(cn), *alt]
        cert = (x509.CertificateBuilder().subject_name(_name(cn)).issuer_name(ca.subject)
                .public_key(key.public_key()).serial_number(x509.random_serial_number())
                .not_valid_before(now - dt.timedelta(minutes=5))
                .not_valid_after(now + dt.timedelta(days=days))
                .add_extension(x509.SubjectAlternativeName(names), critical=False)
                .add_extension(x509.ExtendedKeyUsage([ExtendedKeyUsageOID.SERVER_AUTH,
                                                      ExtendedKeyUsageOID.CLIENT_AUTH]), critical=False)
                .add_extension(x509.BasicConstraints(ca=False, path_length=None), critical=True)
                .sign(ca_key, hashes.SHA256()))
        (out / f"{cn}.pem").write_bytes(cert.public_bytes(serialization.Encoding.PEM))
        _write_key(out / f"{cn}.key", key)
        written += [out / f"{cn}.pem", out / f"{cn}.key"]
    return written


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="tdacm certs", description=__doc__.split("\n\n")[0])
    sub = parser.add_subparsers(dest="cmd", required=True)
    gen = sub.add_parser("generate", help="write a CA and the identity certificates")
    gen.add_argument("dir", type=Path)
    gen.add_argument("--san", action="append", default=None,
                     help="DNS name or IP of the routers (repeat); default localhost, 127.0.0.1")
    gen.add_argument("--days", type=int, default=365)
    gen.add_argument("--only", action="append", default=None, choices=IDENTITIES,
                     metavar="NAME", help="issue only this identity (repeat); default: all of "
                     + ", ".join(IDENTITIES))
    acl = sub.add_parser("acl", help="print a router's access control (JSON5)")
    acl.add_argument("side", choices=SIDES)
    args = parser.parse_args(argv)
    if args.cmd == "acl":
        print(router_config(args.side), end="")
        return 0
    files = generate(args.dir, args.san or ["localhost", "127.0.0.1"], args.days,
                     tuple(args.only) if args.only else IDENTITIES)
    print(f"wrote {len(files)} files to {args.dir}: {', '.join(f.name for f in files)}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
