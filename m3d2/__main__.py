from m3d2.cli import main

raise SystemExit(main())
