import os
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

# One CPU thread per launch in each test process: xdist already runs one worker per core, and
# range launches on top would oversubscribe them (solver/passes.py). tests/test_cpu_threads.py sets
# its own thread counts; TURBSPH_CPU_THREADS=2 pytest ... runs the whole suite threaded.
os.environ.setdefault("TURBSPH_CPU_THREADS", "1")
