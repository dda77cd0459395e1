"""MAVLink telemetry bridge: each vehicle and target of a run is one MAVLink system.

`geo` (local east-north <-> latitude/longitude, NED, headings), `systems` (who is which
system), `telemetry` (message building from the latest fleet messages), `commands`
(ground-station commands -> fleet actions), `params` (read-only parameters), `mission` (the
path as a mission) and `ftp` (FTP refused) are pure; `bridge` holds the sockets and the loop.

MAVLink 2 is selected here, before any module imports pymavlink's mavutil.
"""

import os

os.environ.setdefault("MAVLINK20", "1")
