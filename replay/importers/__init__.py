"""Parsers of public-dataset file formats into drivers.records (pure: text in, records out).

``drive_csv``: the drive0708 CSV layout (imu.csv, gnss_rtk.csv).
``rtklib_pos``: RTKLIB ``.pos`` solution text.
"""
