"""Runs a command that must fail cleanly and prints its stderr for FileCheck.

usage: expect_error.py [--no-output PATH]... -- COMMAND ARGS...

Fails (exit 1, with the reason) unless COMMAND exits with exactly 1 (the
driver's "error" code: not 2, an internal error, and not a signal, a
crash), writes exactly one line to stderr, and leaves none of the
--no-output paths behind (no partial output, no temporary file).
"""
import os
import subprocess
import sys

args = sys.argv[1:]
outputs = []
while args and args[0] == "--no-output":
    outputs.append(args[1])
    args = args[2:]
if not args or args[0] != "--":
    sys.exit("usage: expect_error.py [--no-output PATH]... -- COMMAND ARGS...")
cmd = args[1:]

for path in outputs:
    if os.path.lexists(path):
        os.remove(path)
proc = subprocess.run(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
err = proc.stderr.decode("utf-8", "replace")
sys.stdout.write(err)
problems = []
if proc.returncode != 1:
    what = f"signal {-proc.returncode}" if proc.returncode < 0 else f"exit code {proc.returncode}"
    problems.append(f"expected exit code 1, got {what}")
if err.count("\n") != 1 or not err.endswith("\n"):
    problems.append(f"expected one line on stderr, got {err.count(chr(10))}")
for path in outputs:
    for p in (path, path + ".tmp"):
        if os.path.lexists(p):
            problems.append(f"partial output left behind: {p}")
if problems:
    print("expect_error: " + "; ".join(problems) + ": " + " ".join(cmd))
    sys.exit(1)
