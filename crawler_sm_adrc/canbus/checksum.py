"""Frame checksums, selectable by name in the mapping file.

Each algorithm folds the frame's bytes other than the checksum byte into one byte. The M8 board's
real algorithm is unpublished; these are the ones small motor boards commonly use, so a user
with the real spec most likely only changes the name in ``m8_mapping.yaml``.
"""

from __future__ import annotations

from typing import Callable, Iterable


def xor8(data: Iterable[int]) -> int:
    """XOR of the bytes."""
    out = 0
    for b in data:
        out ^= b
    return out


def sum8(data: Iterable[int]) -> int:
    """Sum of the bytes modulo 256."""
    return sum(data) & 0xFF


def sum8_neg(data: Iterable[int]) -> int:
    """Two's complement of the byte sum: the bytes plus the checksum sum to 0 modulo 256."""
    return (-sum(data)) & 0xFF


def _crc8_table(poly: int) -> tuple[int, ...]:
    table = []
    for byte in range(256):
        crc = byte
        for _ in range(8):
            crc = ((crc << 1) ^ poly) & 0xFF if crc & 0x80 else (crc << 1) & 0xFF
        table.append(crc)
    return tuple(table)


_J1850 = _crc8_table(0x1D)


def crc8_j1850(data: Iterable[int]) -> int:
    """CRC-8/SAE-J1850 (poly 0x1D, init 0xFF, final XOR 0xFF), the AUTOSAR E2E profile 1 CRC."""
    crc = 0xFF
    for b in data:
        crc = _J1850[crc ^ b]
    return crc ^ 0xFF


ALGORITHMS: dict[str, Callable[[Iterable[int]], int]] = {
    "xor8": xor8,
    "sum8": sum8,
    "sum8_neg": sum8_neg,
    "crc8_j1850": crc8_j1850,
}


def get(name: str) -> Callable[[Iterable[int]], int]:
    """The checksum function called ``name``; ValueError listing the known names otherwise."""
    try:
        return ALGORITHMS[name]
    except (KeyError, TypeError):
        raise ValueError(f"unknown checksum algorithm {name!r}; known: {sorted(ALGORITHMS)}") from None
