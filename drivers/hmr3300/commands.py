"""Commands to an HMR3300 (``*X<cr><lf>``, datasheet p. 6); ``#I`` answers an invalid one.

Most commands need output stopped first (``*S`` toggles start/stop; the
factory default is started, so the first ``*S`` stops).  ``*H`` and ``*M``
are saved in non-volatile memory.  Calibration (``*C``/``*E``) and ``#``
configuration commands are UNCONFIRMED for the HMR3300 and not offered.
"""

from __future__ import annotations

HEADING_MODE = b"*H\r\n"  # heading, pitch, roll at 8 Hz
MAGNETOMETER_MODE = b"*M\r\n"  # MagX, MagY, MagZ counts at 8 Hz
START_STOP = b"*S\r\n"  # toggle continuous output
QUERY = b"*Q\r\n"  # one line in the current mode; only while stopped

# Put a unit that may be in either state into continuous heading output: the
# caller stops it (*S) only if lines are arriving, then selects the mode and
# starts it again.
SELECT_HEADING = START_STOP + HEADING_MODE + START_STOP
SELECT_MAGNETOMETER = START_STOP + MAGNETOMETER_MODE + START_STOP
