from antenna_testbed.orchestrator.frontends.cli import entry

raise SystemExit(entry())
