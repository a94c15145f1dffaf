import pytest
from hypothesis import given, strategies as st

from crawler_sm_adrc.canbus import checksum

payloads = st.binary(min_size=0, max_size=7)


def test_known_values():
    # CRC-8/SAE-J1850 check value of the CRC catalogue
    assert checksum.crc8_j1850(b"123456789") == 0x4B
    assert checksum.xor8(bytes([0x12, 0x34, 0x56])) == 0x12 ^ 0x34 ^ 0x56
    assert checksum.sum8(bytes([0xF0, 0x20, 0x01])) == 0x11
    assert checksum.sum8_neg(bytes([0xF0, 0x20, 0x01])) == 0xEF


@given(payloads)
def test_sum8_neg_makes_the_frame_sum_to_zero(data):
    assert (sum(data) + checksum.sum8_neg(data)) % 256 == 0


@given(payloads.filter(len), st.data())
def test_every_algorithm_sees_a_single_bit_flip(data, draw):
    i = draw.draw(st.integers(0, len(data) - 1))
    bit = draw.draw(st.integers(0, 7))
    flipped = bytearray(data)
    flipped[i] ^= 1 << bit
    for name, fn in checksum.ALGORITHMS.items():
        assert fn(data) != fn(flipped), name


def test_unknown_name_lists_the_known_ones():
    with pytest.raises(ValueError, match="crc8_j1850"):
        checksum.get("crc32")
    assert checksum.get("xor8") is checksum.xor8
