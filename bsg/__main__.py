from bsg.cli import main

raise SystemExit(main())
