"""The ADIS16405's SPI protocol as its datasheet gives it (docs/imu.md): register map,
the 16-bit command words, the output words' flags and scales. Shared by the master's
driver (firmware/master/imu.py), the part's model (plant/imu/adis16405.py) and the bus
traces, as the leg protocol is (the firmware never sees the model, only these facts).

A command word: bit 15 clear reads the register at bits 14:8 (its contents come out in
the next word); bit 15 set writes the low byte to the byte address in bits 14:8 (a 16-bit
register's low byte at its even address, its high byte at the odd one). Reading GLOB_CMD
(0x3E00) starts a burst: the next 12 words are BURST's registers, one sample.
"""

from __future__ import annotations

# -- the register map (byte addresses; a 16-bit register sits at the even one) ----------
FLASH_CNT = 0x00
SUPPLY_OUT = 0x02
XGYRO_OUT, YGYRO_OUT, ZGYRO_OUT = 0x04, 0x06, 0x08
XACCL_OUT, YACCL_OUT, ZACCL_OUT = 0x0A, 0x0C, 0x0E
XMAGN_OUT, YMAGN_OUT, ZMAGN_OUT = 0x10, 0x12, 0x14
TEMP_OUT = 0x16
AUX_ADC = 0x18
XGYRO_OFF, YGYRO_OFF, ZGYRO_OFF = 0x1A, 0x1C, 0x1E
XACCL_OFF, YACCL_OFF, ZACCL_OFF = 0x20, 0x22, 0x24
XMAGN_HIF, YMAGN_HIF, ZMAGN_HIF = 0x26, 0x28, 0x2A
XMAGN_SIF, YMAGN_SIF, ZMAGN_SIF = 0x2C, 0x2E, 0x30
GPIO_CTRL = 0x32
MSC_CTRL = 0x34
SMPL_PRD = 0x36
SENS_AVG = 0x38
SLP_CNT = 0x3A
DIAG_STAT = 0x3C
GLOB_CMD = 0x3E
ALM_MAG1, ALM_MAG2, ALM_SMPL1, ALM_SMPL2, ALM_CTRL = 0x40, 0x42, 0x44, 0x46, 0x48
AUX_DAC = 0x4A
PRODUCT_ID = 0x56

NAMES = {globals()[n]: n for n in (
    "FLASH_CNT SUPPLY_OUT XGYRO_OUT YGYRO_OUT ZGYRO_OUT XACCL_OUT YACCL_OUT ZACCL_OUT "
    "XMAGN_OUT YMAGN_OUT ZMAGN_OUT TEMP_OUT AUX_ADC XGYRO_OFF YGYRO_OFF ZGYRO_OFF XACCL_OFF "
    "YACCL_OFF ZACCL_OFF XMAGN_HIF YMAGN_HIF ZMAGN_HIF XMAGN_SIF YMAGN_SIF ZMAGN_SIF GPIO_CTRL "
    "MSC_CTRL SMPL_PRD SENS_AVG SLP_CNT DIAG_STAT GLOB_CMD ALM_MAG1 ALM_MAG2 ALM_SMPL1 "
    "ALM_SMPL2 ALM_CTRL AUX_DAC PRODUCT_ID").split()}

BURST = (SUPPLY_OUT, XGYRO_OUT, YGYRO_OUT, ZGYRO_OUT, XACCL_OUT, YACCL_OUT, ZACCL_OUT,
         XMAGN_OUT, YMAGN_OUT, ZMAGN_OUT, TEMP_OUT, AUX_ADC)      # burst order, 12 words
BURST_CMD = GLOB_CMD << 8                 # 0x3E00
BURST_WORDS = 1 + len(BURST)              # the command, then 12 data words: 26 bytes

ND = 0x8000                 # output word: a sample newer than this register's last read
EA = 0x4000                 # output word: DIAG_STAT has a flag set
PRODUCT_ID_VALUE = 16405    # 0x4015: the part number in decimal

# DIAG_STAT flags
DIAG_SPI_FAILURE = 1 << 3
DIAG_OVER_RANGE = 1 << 4

# GLOB_CMD bits
CMD_AUTONULL = 1 << 0
CMD_FACTORY_RESTORE = 1 << 1
CMD_SOFTWARE_RESET = 1 << 7

# SPI: mode 3, 16-bit words; SCLK limits; the stall between words outside a burst
SPI_MODE = 3
MAX_SCLK_HZ = 2_000_000
MAX_BURST_SCLK_HZ = 1_000_000
STALL_NS = 9_000
STARTUP_NS = 170_000_000                  # power-on or reset to the first answer

# scales: (range, units per LSB) of the gyro by SENS_AVG[10:8], °/s
GYRO_RANGES = {0b001: (75.0, 0.0125), 0b010: (150.0, 0.025), 0b100: (300.0, 0.05)}
ACCEL_RANGE_G, ACCEL_LSB_G = 18.0, 3.333e-3
MAGN_RANGE_GAUSS, MAGN_LSB_GAUSS = 2.5, 0.5e-3
SUPPLY_LSB_V = 2.418e-3
TEMP_LSB_C, TEMP_ZERO_C = 0.14, 25.0
AUX_ADC_LSB_V = 0.8058e-3
SMPL_PRD_TIME_BASE = 0x80                 # the slow time base, 1638.4/31 Hz
TIME_BASE_HZ = 1638.4


def read_word(addr: int) -> int:
    return (addr & 0x7F) << 8


def write_words(addr: int, value: int) -> tuple[int, int]:
    """The two write words that set a 16-bit register: low byte, then high byte."""
    a = addr & 0x7E
    return 0x8000 | a << 8 | (value & 0xFF), 0x8000 | (a | 1) << 8 | (value >> 8 & 0xFF)


def gyro_scale(sens_avg: int) -> tuple[float, float]:
    """(range, °/s per LSB) for a SENS_AVG value (an unknown range code reads as ±300)."""
    return GYRO_RANGES.get((sens_avg >> 8) & 0x7, GYRO_RANGES[0b100])


def sample_rate_hz(smpl_prd: int) -> float:
    base = TIME_BASE_HZ / (31 if smpl_prd & SMPL_PRD_TIME_BASE else 1)
    return base / ((smpl_prd & 0x7F) + 1)


def signed(v: int, bits: int) -> int:
    v &= (1 << bits) - 1
    return v - (1 << bits) if v & (1 << (bits - 1)) else v


def output_format(addr: int, sens_avg: int) -> tuple[int, bool, float]:
    """(data bits, signed, units per LSB) of an output register. Gyro °/s, accel g,
    magn gauss, supply V, temperature °C above TEMP_ZERO_C, AUX ADC V."""
    if addr in (XGYRO_OUT, YGYRO_OUT, ZGYRO_OUT):
        return 14, True, gyro_scale(sens_avg)[1]
    if addr in (XACCL_OUT, YACCL_OUT, ZACCL_OUT):
        return 14, True, ACCEL_LSB_G
    if addr in (XMAGN_OUT, YMAGN_OUT, ZMAGN_OUT):
        return 14, True, MAGN_LSB_GAUSS
    if addr == SUPPLY_OUT:
        return 14, False, SUPPLY_LSB_V
    if addr == TEMP_OUT:
        return 12, True, TEMP_LSB_C
    if addr == AUX_ADC:
        return 12, False, AUX_ADC_LSB_V
    raise ValueError(f"0x{addr:02X} is not an output register")


def output_counts(addr: int, word: int) -> int:
    """The data field of an output word as an integer count (signed where it is)."""
    bits, is_signed, _lsb = output_format(addr, 0)
    return signed(word, bits) if is_signed else word & ((1 << bits) - 1)


def output_value(addr: int, word: int, sens_avg: int) -> float:
    return output_counts(addr, word) * output_format(addr, sens_avg)[2]


def describe(word: int) -> str:
    """A command word in words: 'read PRODUCT_ID', 'write SMPL_PRD.lo = 0x01', 'burst'."""
    addr = (word >> 8) & 0x7F
    name = NAMES.get(addr & 0x7E, f"0x{addr & 0x7E:02X}")
    if word & 0x8000:
        return f"write {name}.{'hi' if addr & 1 else 'lo'} = 0x{word & 0xFF:02X}"
    if addr & 0x7E == GLOB_CMD:
        return "burst"
    return f"read {name}"
