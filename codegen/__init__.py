"""Code generator: the model's CasADi Functions to dependency-free C (generated_c/).

``uvms generate`` (``codegen.cli``) builds the model from a parameter file and writes, for each
kernel listed in ``codegen.kernels.KERNELS``, a double-precision and a single-precision C file
pair with a checked, documented API (``codegen.generate``). The C is emitted by our own emitter
from the SX instruction list of each Function (``codegen.emitter``), so the float output is clean
single precision. See docs/codegen.md.
"""

GENERATOR_VERSION = "1.0.0"

__all__ = ["GENERATOR_VERSION"]
