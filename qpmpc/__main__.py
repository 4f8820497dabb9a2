from qpmpc.cli import main

raise SystemExit(main())
