from granbench.cli import main

raise SystemExit(main())
