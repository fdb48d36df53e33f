from uavspline.cli import main

raise SystemExit(main())
