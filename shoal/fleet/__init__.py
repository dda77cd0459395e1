"""Running a fleet: the launcher of `shoal run`, fault schedules and campaigns, access control
of the router topology, the relay of the router link, and the live fuzzer."""
