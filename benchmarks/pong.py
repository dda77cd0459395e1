"""Echo process for the Zenoh round-trip benchmark: answers every b/ping with b/pong."""

import os
import sys
import threading

from shoal.runtime.transport import ZenohBus, ZenohOptions


def main(endpoint: str) -> None:
    bus = ZenohBus(ZenohOptions(listen=[endpoint]))
    bus.subscribe("bench/ping", lambda k, p: bus.publish("bench/pong", p))
    bus.token("bench/alive/pong")
    threading.Event().wait(float(sys.argv[2]) if len(sys.argv) > 2 else 60.0)
    os._exit(0)


if __name__ == "__main__":
    main(sys.argv[1])
