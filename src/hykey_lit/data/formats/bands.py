"""The XIMEA MQ022HG-IM-SM4x4 mosaic: band positions and wavelengths (docs/protocol.md, Demosaicing)."""

from __future__ import annotations

import numpy as np

MOSAIC = 4
N_BANDS = MOSAIC * MOSAIC

# Wavelength (nm) of the filter at (row, col) of the 4x4 cell; raw index k = 4 * row + col.
_CELL_WAVELENGTHS = np.array([
    [570.223, 581.096, 589.134, 596.804],
    [532.396, 545.122, 550.338, 563.194],
    [496.317, 505.908, 513.841, 525.338],
    [458.932, 468.175, 474.430, 484.052],
])

# Output band b (ascending wavelength) takes raw index RAW_INDEX[b].
RAW_INDEX = np.array([12, 13, 14, 15, 8, 9, 10, 11, 4, 5, 6, 7, 0, 1, 2, 3])
BAND_ROW = RAW_INDEX // MOSAIC  # row offset of each output band in the cell
BAND_COL = RAW_INDEX % MOSAIC
WAVELENGTHS_NM = _CELL_WAVELENGTHS.reshape(-1)[RAW_INDEX]

# Bands of the pseudo-RGB rendering used for display (docs/protocol.md, RGB frames): R, G, B = 597, 532, 459 nm.
PSEUDO_RGB_BANDS = (15, 8, 0)
# The band HSI intrinsics were calibrated on (545 nm).
CALIBRATION_BAND = 9

# The real camera's raw-count 99th percentiles per band and its dark level (docs/protocol.md, Band statistics: 1st
# percentiles 10-13 counts): where the synthetic generator and the converter put their counts.
RAW_P99_COUNTS = np.array([504, 577, 605, 674, 702, 761, 793, 788, 728, 747, 762, 806, 869, 917, 1020, 1023.0])
DARK_COUNTS = 10.0
