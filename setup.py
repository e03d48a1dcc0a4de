"""Build hook for synth's one compiled module (everything else is in pyproject.toml).

``synth._kernels`` holds the graph build's per-pair loops (synth._native calls them through
ctypes). It is optional: where no C compiler is found the install goes on without it and
synth runs the same numpy code, with the same answers, more slowly.
"""

import sys

from setuptools import Extension, setup

# No fused multiply-adds: the loops must round exactly as the numpy expressions they mirror.
flags = [] if sys.platform == "win32" else ["-O2", "-ffp-contract=off", "-fno-fast-math"]

setup(ext_modules=[Extension("synth._kernels", ["synth/_kernels.c"], extra_compile_args=flags,
                             optional=True)])
