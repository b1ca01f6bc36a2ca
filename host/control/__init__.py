"""Control engineering for the rig controller: system identification (sysid), PID
tuning (tune) and the WOB gain-schedule file (schedule)."""
