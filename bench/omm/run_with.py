"""Runs a script with another build of microbake._native in its place (the old / new bench runs):

.venv/bin/python bench/omm/run_with.py OLD/_native.cpython-311-x86_64-linux-gnu.so bench/omm/bench.py ...
"""

import importlib.util
import runpy
import sys

so = sys.argv.pop(1)
spec = importlib.util.spec_from_file_location("microbake._native", so)
mod = importlib.util.module_from_spec(spec)
sys.modules["microbake._native"] = mod
spec.loader.exec_module(mod)
script = sys.argv[1]
sys.argv = sys.argv[1:]
runpy.run_path(script, run_name="__main__")
