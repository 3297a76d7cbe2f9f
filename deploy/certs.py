"""``v2v certs``: a development CA, per-party TLS certificates and message-signing keys.

Layout of a certificate folder ``DIR`` (what the other modules expect)::

    DIR/ca.crt              the CA certificate (ECDSA P-256): the only trust anchor
    DIR/ca.key              the CA private key (keep it off the vehicles; 0600)
    DIR/NAME/tls.crt        TLS certificate of party NAME (ECDSA P-256, CN = NAME, SANs)
    DIR/NAME/tls.key        its private key (PKCS#8 PEM, 0600)
    DIR/NAME/sign.crt       message-signing certificate (Ed25519, CN = NAME, signed by the CA)
    DIR/NAME/sign.key       its Ed25519 private key (PKCS#8 PEM, 0600)

``NAME`` is a vehicle id, ``router`` or ``harness``; the Zenoh ACL (:mod:`deploy.acl`)
matches subjects by the TLS certificate's common name, and :class:`proto.auth.Verifier`
maps signer names to the Ed25519 keys of the signing certificates.

TLS keys are ECDSA P-256 with SHA-256 signatures: accepted by rustls/webpki (Zenoh's TLS
stack). Ed25519 is used only for message signatures (proto.auth), never for TLS.

API used by the services::

    tls_files_for(certs_dir, name) -> services.zconfig.TlsFiles
    load_signer(certs_dir, name) -> proto.auth.Signer
    load_verifier(certs_dir, names=None) -> proto.auth.Verifier   # CA-checked signing certs
    init_ca(out_dir), issue(out_dir, name, ips=("127.0.0.1",), dns=("localhost",))

Not defended here: this is a *development* CA. Its key sits on disk unencrypted, there is
no revocation (CRL/OCSP) and no key rotation; a leaked vehicle key lets its holder speak
as that vehicle until the CA is replaced.
"""

from __future__ import annotations

import argparse
import datetime as dt
import ipaddress
import os
import sys
from pathlib import Path

from cryptography import x509
from cryptography.exceptions import InvalidSignature
from cryptography.hazmat.primitives import hashes, serialization
from cryptography.hazmat.primitives.asymmetric import ec, ed25519
from cryptography.x509.oid import ExtendedKeyUsageOID, NameOID

HELP = "development CA, per-vehicle/router/harness TLS certificates and signing keys"

CA_CERT, CA_KEY = "ca.crt", "ca.key"
TLS_CERT, TLS_KEY, SIGN_CERT, SIGN_KEY = "tls.crt", "tls.key", "sign.crt", "sign.key"
_VALID_DAYS = 365


class CertError(ValueError):
    """A certificate folder is missing, malformed or not signed by its CA."""


def _name(cn: str) -> x509.Name:
    return x509.Name([x509.NameAttribute(NameOID.COMMON_NAME, cn),
                      x509.NameAttribute(NameOID.ORGANIZATION_NAME, "v2v-defence dev")])


def _write(path: Path, data: bytes, private: bool = False) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o600 if private else 0o644)
    with os.fdopen(fd, "wb") as f:
        f.write(data)


def _key_pem(key) -> bytes:
    return key.private_bytes(serialization.Encoding.PEM, serialization.PrivateFormat.PKCS8,
                             serialization.NoEncryption())


def _check_name(name: str) -> str:
    from proto.keys import check_vehicle_id

    return check_vehicle_id(name)  # same alphabet as key chunks: CN == key chunk


def init_ca(out_dir: str | Path, force: bool = False, common_name: str = "v2v-dev-ca") -> Path:
    """Create ``ca.crt``/``ca.key`` in ``out_dir`` (refuses to overwrite unless ``force``)."""
    out = Path(out_dir)
    if (out / CA_KEY).exists() and not force:
        raise CertError(f"{out / CA_KEY} exists (use --force to replace the CA)")
    key = ec.generate_private_key(ec.SECP256R1())
    now = dt.datetime.now(dt.timezone.utc)
    ski = x509.SubjectKeyIdentifier.from_public_key(key.public_key())
    cert = (x509.CertificateBuilder().subject_name(_name(common_name)).issuer_name(_name(common_name))
            .public_key(key.public_key()).serial_number(x509.random_serial_number())
            .not_valid_before(now - dt.timedelta(minutes=5))
            .not_valid_after(now + dt.timedelta(days=10 * _VALID_DAYS))
            .add_extension(x509.BasicConstraints(ca=True, path_length=0), critical=True)
            .add_extension(x509.KeyUsage(digital_signature=False, content_commitment=False,
                                         key_encipherment=False, data_encipherment=False,
                                         key_agreement=False, key_cert_sign=True, crl_sign=True,
                                         encipher_only=False, decipher_only=False), critical=True)
            .add_extension(ski, critical=False)
            .sign(key, hashes.SHA256()))
    _write(out / CA_KEY, _key_pem(key), private=True)
    _write(out / CA_CERT, cert.public_bytes(serialization.Encoding.PEM))
    return out / CA_CERT


def _load_ca(out: Path):
    try:
        cert = x509.load_pem_x509_certificate((out / CA_CERT).read_bytes())
        key = serialization.load_pem_private_key((out / CA_KEY).read_bytes(), password=None)
    except FileNotFoundError as e:
        raise CertError(f"no CA in {out} (run `v2v certs init --out {out}` first): {e}") from None
    if not isinstance(key, ec.EllipticCurvePrivateKey):
        raise CertError(f"{out / CA_KEY} is not an ECDSA key")
    return cert, key


def _leaf(ca_cert, ca_key, cn: str, public_key, sans: list[x509.GeneralName] | None,
          tls: bool) -> x509.Certificate:
    now = dt.datetime.now(dt.timezone.utc)
    usage = x509.KeyUsage(digital_signature=True, content_commitment=not tls, key_encipherment=False,
                          data_encipherment=False, key_agreement=False, key_cert_sign=False,
                          crl_sign=False, encipher_only=False, decipher_only=False)
    b = (x509.CertificateBuilder().subject_name(_name(cn)).issuer_name(ca_cert.subject)
         .public_key(public_key).serial_number(x509.random_serial_number())
         .not_valid_before(now - dt.timedelta(minutes=5))
         .not_valid_after(now + dt.timedelta(days=_VALID_DAYS))
         .add_extension(x509.BasicConstraints(ca=False, path_length=None), critical=True)
         .add_extension(usage, critical=True)
         .add_extension(x509.AuthorityKeyIdentifier.from_issuer_public_key(ca_key.public_key()),
                        critical=False))
    if tls:
        b = b.add_extension(x509.ExtendedKeyUsage([ExtendedKeyUsageOID.SERVER_AUTH,
                                                   ExtendedKeyUsageOID.CLIENT_AUTH]), critical=False)
    if sans:
        b = b.add_extension(x509.SubjectAlternativeName(sans), critical=False)
    return b.sign(ca_key, hashes.SHA256())


def issue(out_dir: str | Path, name: str, ips: tuple[str, ...] = ("127.0.0.1",),
          dns: tuple[str, ...] = ("localhost",)) -> Path:
    """Issue TLS (ECDSA P-256) and signing (Ed25519) certificates for ``name``; returns DIR/NAME."""
    out = Path(out_dir)
    _check_name(name)
    ca_cert, ca_key = _load_ca(out)
    try:
        sans: list[x509.GeneralName] = [x509.IPAddress(ipaddress.ip_address(i)) for i in ips]
    except ValueError as e:
        raise CertError(f"bad --ip: {e}") from None
    sans += [x509.DNSName(d) for d in (*dns, name)]
    tls_key = ec.generate_private_key(ec.SECP256R1())
    sign_key = ed25519.Ed25519PrivateKey.generate()
    tls_cert = _leaf(ca_cert, ca_key, name, tls_key.public_key(), sans, tls=True)
    sign_cert = _leaf(ca_cert, ca_key, name, sign_key.public_key(), None, tls=False)
    d = out / name
    _write(d / TLS_KEY, _key_pem(tls_key), private=True)
    _write(d / TLS_CERT, tls_cert.public_bytes(serialization.Encoding.PEM))
    _write(d / SIGN_KEY, _key_pem(sign_key), private=True)
    _write(d / SIGN_CERT, sign_cert.public_bytes(serialization.Encoding.PEM))
    return d


def tls_files_for(certs_dir: str | Path, name: str):
    """The mTLS files of party ``name`` as :class:`services.zconfig.TlsFiles`."""
    from services.zconfig import TlsFiles

    d = Path(certs_dir)
    try:
        return TlsFiles(str(d / CA_CERT), str(d / name / TLS_CERT), str(d / name / TLS_KEY))
    except ValueError as e:
        raise CertError(f"{e} (issue it with `v2v certs issue {name} --out {d}`)") from None


def load_signer(certs_dir: str | Path, name: str):
    """:class:`proto.auth.Signer` for ``name`` from ``DIR/NAME/sign.key``."""
    from proto.auth import Signer

    path = Path(certs_dir) / name / SIGN_KEY
    try:
        key = serialization.load_pem_private_key(path.read_bytes(), password=None)
    except (OSError, ValueError) as e:
        raise CertError(f"cannot load signing key {path}: {e}") from None
    if not isinstance(key, ed25519.Ed25519PrivateKey):
        raise CertError(f"{path} is not an Ed25519 key")
    return Signer(name, key)


def verify_signing_cert(ca_cert: x509.Certificate, cert: x509.Certificate,
                        now: dt.datetime | None = None) -> str:
    """Check ``cert`` is an Ed25519 signing certificate issued by ``ca_cert`` and valid now;
    returns its common name."""
    try:
        cert.verify_directly_issued_by(ca_cert)
    except (ValueError, TypeError, InvalidSignature) as e:
        raise CertError(f"signing certificate not issued by the CA: {e or type(e).__name__}") from None
    now = now or dt.datetime.now(dt.timezone.utc)
    if not (cert.not_valid_before_utc <= now <= cert.not_valid_after_utc):
        raise CertError("signing certificate outside its validity period")
    if not isinstance(cert.public_key(), ed25519.Ed25519PublicKey):
        raise CertError("signing certificate does not hold an Ed25519 key")
    cns = cert.subject.get_attributes_for_oid(NameOID.COMMON_NAME)
    if len(cns) != 1:
        raise CertError("signing certificate needs exactly one common name")
    return _check_name(str(cns[0].value))


def load_verifier(certs_dir: str | Path, names: list[str] | None = None):
    """:class:`proto.auth.Verifier` trusting every ``DIR/*/sign.crt`` (or only ``names``)
    that is issued by ``DIR/ca.crt``, valid now, and whose CN equals its folder name."""
    from proto.auth import Verifier

    d = Path(certs_dir)
    try:
        ca = x509.load_pem_x509_certificate((d / CA_CERT).read_bytes())
    except (OSError, ValueError) as e:
        raise CertError(f"cannot load CA certificate {d / CA_CERT}: {e}") from None
    folders = [d / n for n in names] if names is not None else sorted(
        p.parent for p in d.glob(f"*/{SIGN_CERT}"))
    trusted = {}
    for folder in folders:
        try:
            cert = x509.load_pem_x509_certificate((folder / SIGN_CERT).read_bytes())
        except (OSError, ValueError) as e:
            raise CertError(f"cannot load {folder / SIGN_CERT}: {e}") from None
        cn = verify_signing_cert(ca, cert)
        if cn != folder.name:
            raise CertError(f"{folder / SIGN_CERT}: CN {cn!r} does not match folder {folder.name!r}")
        trusted[cn] = cert.public_key()
    return Verifier(trusted)


def add_arguments(p: argparse.ArgumentParser) -> None:
    sub = p.add_subparsers(dest="certs_command", metavar="ACTION", required=True)
    i = sub.add_parser("init", help="create a development CA")
    i.add_argument("--out", required=True, help="certificate folder")
    i.add_argument("--force", action="store_true", help="replace an existing CA")
    s = sub.add_parser("issue", help="issue TLS + signing certificates (CN = NAME)")
    s.add_argument("names", nargs="+", metavar="NAME", help="vehicle id, 'router' or 'harness'")
    s.add_argument("--out", required=True, help="certificate folder holding the CA")
    s.add_argument("--ip", action="append", default=None, help="IP SAN (repeatable; default 127.0.0.1)")
    s.add_argument("--dns", action="append", default=None, help="DNS SAN (repeatable; default localhost)")


def run(args: argparse.Namespace) -> int:
    try:
        if args.certs_command == "init":
            print(f"v2v certs: CA {init_ca(args.out, force=args.force)}")
        else:
            ips = tuple(args.ip) if args.ip else ("127.0.0.1",)
            dns = tuple(args.dns) if args.dns else ("localhost",)
            for name in args.names:
                print(f"v2v certs: issued {issue(args.out, name, ips, dns)}")
    except (CertError, ValueError, OSError) as e:
        print(f"v2v certs: {e}", file=sys.stderr)
        return 2
    return 0
