"""Writes the tiny bench logs the reader tests of `calibration::recording` read:
`asammdf.mf4` (by asammdf) and `pyarrow.parquet` (by pyarrow, snappy, its default).

    python3 -m venv /tmp/venv && /tmp/venv/bin/pip install asammdf==8.8.28 pyarrow numpy
    /tmp/venv/bin/python calibration/tests/data/make_fixtures.py

Both hold 150 samples at 1 ms from t = 0.5 s: motor_angle = 0.01 k, a current in mA named
'Iq_mA' (2.0 + 0.001 k A) and clamp_force_sensor = 10 k. In the MDF4 file the current is
invalid (invalidation bit) at samples 20 and 21, and a second channel group holds
motor_speed at 2 ms; in the Parquet file clamp_force_sensor is null
at sample 30 and NaN at sample 31.
"""

from pathlib import Path

import numpy as np

HERE = Path(__file__).parent
N = 150
k = np.arange(N)
time = 0.5 + k * 1e-3
angle = 0.01 * k
current_ma = 2000.0 + 1.0 * k
force = 10.0 * k


def mdf4():
    from asammdf import MDF, Signal

    invalid = np.zeros(N, dtype=bool)
    invalid[[20, 21]] = True
    mdf = MDF(version="4.10")
    mdf.append(
        [
            Signal(angle, time, name="motor_angle", unit="rad"),
            Signal(
                current_ma,
                time,
                name="Iq_mA",
                unit="mA",
                invalidation_bits=invalid,
            ),
            Signal(force, time, name="clamp_force_sensor", unit="N"),
        ]
    )
    slow = np.arange(0, N, 2)
    mdf.append([Signal(5.0 * slow, time[slow], name="motor_speed", unit="rad/s")])
    mdf.save(HERE / "asammdf.mf4", overwrite=True)


def parquet():
    import pyarrow as pa
    import pyarrow.parquet as pq

    sensor = [float(f) for f in force]
    sensor[30] = None
    sensor[31] = float("nan")
    table = pa.table(
        {
            "time": time,
            "motor_angle": angle,
            "Iq_mA": current_ma.astype(np.float32),
            "clamp_force_sensor": pa.array(sensor, type=pa.float64()),
        }
    )
    pq.write_table(table, HERE / "pyarrow.parquet")


mdf4()
parquet()
