import sys

from course_il.cli import main

sys.exit(main())
