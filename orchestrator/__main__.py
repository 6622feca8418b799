from antenna_testbed.orchestrator.frontends.cli import main

raise SystemExit(main())
