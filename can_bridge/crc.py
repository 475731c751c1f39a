"""Checksums for frame protection.

- ``crc8_sae_j1850``: CRC-8/SAE-J1850, poly 0x1D, init 0xFF, xorout 0xFF, not
  reflected; check value 0x4B for b"123456789". The project's own DBC uses it.
- ``crc8_autosar``: CRC-8/AUTOSAR (8H2F), poly 0x2F, init 0xFF, xorout 0xFF;
  check value 0xDF.

Both are table-driven here (256-entry tables built from the polynomial, MSB first,
no reflection) because the bridge checks every frame; the tests hold them to
crccheck's implementations (installed with cantools) and to the published check
values. The protected bytes are the
payload without the checksum byte, followed by the two bytes of the arbitration
id (little-endian) when ``data_id`` is set, so a frame read under a wrong id fails.
"""

from __future__ import annotations



def _table(poly: int) -> bytes:
    out = bytearray(256)
    for i in range(256):
        reg = i
        for _ in range(8):
            reg = ((reg << 1) ^ poly) & 0xFF if reg & 0x80 else (reg << 1) & 0xFF
        out[i] = reg
    return bytes(out)


def _crc8(poly: int, init: int, xorout: int):
    table = _table(poly)

    def crc(data: bytes) -> int:
        reg = init
        for b in data:
            reg = table[reg ^ b]
        return reg ^ xorout
    return crc


crc8_sae_j1850 = _crc8(0x1D, 0xFF, 0xFF)
crc8_sae_j1850.__doc__ = "CRC-8/SAE-J1850 of data (poly 0x1D, init 0xFF, xorout 0xFF)."
crc8_autosar = _crc8(0x2F, 0xFF, 0xFF)
crc8_autosar.__doc__ = "CRC-8/AUTOSAR (8H2F) of data (poly 0x2F, init 0xFF, xorout 0xFF)."

ALGORITHMS = {
    "crc8_sae_j1850": crc8_sae_j1850,
    "crc8_autosar": crc8_autosar,
}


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
