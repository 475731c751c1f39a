"""Checksums for frame protection.

- ``crc8_sae_j1850``: CRC-8/SAE-J1850, poly 0x1D, init 0xFF, xorout 0xFF, not
  reflected; check value 0x4B for b"123456789". The project's own DBC uses it.
- ``crc8_autosar``: CRC-8/AUTOSAR (8H2F), poly 0x2F, init 0xFF, xorout 0xFF;
  check value 0xDF.

Both come from crccheck (installed with cantools). The protected bytes are the
payload without the checksum byte, followed by the two bytes of the arbitration
id (little-endian) when ``data_id`` is set, so a frame read under a wrong id fails.
"""

from __future__ import annotations

from crccheck.crc import Crc8Autosar, Crc8SaeJ1850

ALGORITHMS = {
    "crc8_sae_j1850": Crc8SaeJ1850.calc,
    "crc8_autosar": Crc8Autosar.calc,
}


def crc8_sae_j1850(data: bytes) -> int:
    return Crc8SaeJ1850.calc(data)


def crc8_autosar(data: bytes) -> int:
    return Crc8Autosar.calc(data)


def algorithm(name: str):
    """The checksum function named ``name``; ValueError lists the known ones."""
    try:
        return ALGORITHMS[name]
    except KeyError:
        raise ValueError(f"checksum algorithm must be one of {', '.join(ALGORITHMS)}, got {name!r}") from None


def protected_bytes(data: bytes, crc_byte: int, arbitration_id: int, data_id: bool) -> bytes:
    """The bytes a checksum covers: the payload less byte ``crc_byte``, then the id."""
    body = bytes(data[:crc_byte]) + bytes(data[crc_byte + 1:])
    if data_id:
        body += (arbitration_id & 0xFFFF).to_bytes(2, "little")
    return body
