from cloudnav.cli import main

raise SystemExit(main())
