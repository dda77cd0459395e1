"""Running a fleet: the launcher of `shoal run`, fault schedules and campaigns, access control
of the router topology, and the live fuzzer."""
