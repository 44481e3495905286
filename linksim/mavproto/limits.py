"""The bounds of our mock vehicle, which the bridge checks before it starts one.

The mock refuses a setting beyond them (a simulation at 10^308 m/s overflows once armed); the
flight bridge refuses the same values as bad input before it launches its own mock, rather than
failing on the mock's refusal.
"""

from __future__ import annotations

#: Fastest simulated clock (K times real time).
MAX_SPEEDUP = 10000.0
#: Largest horizontal speed limit, m/s (the scenario's V_max is bounded the same way).
MAX_SPEED = 1000.0
#: Largest horizontal acceleration limit, m/s².
MAX_ACCEL = 1000.0
#: Highest take-off and return altitude, m (the scenario's H is bounded the same way).
MAX_ALTITUDE = 10000.0
#: Strongest mean wind, m/s (about twice a hurricane's threshold).
MAX_WIND = 70.0
#: Largest turbulence std per horizontal axis, m/s.
MAX_GUST_STD = 30.0
#: Largest GPS noise std, m.
MAX_GPS_NOISE = 1000.0
